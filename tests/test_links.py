"""Every relative link of the committed Markdown (results, README, docs) leads to a file that a fresh
clone has: it exists, `.gitignore` does not hide it, and git tracks it (was: a `runs/` rule hid the
run records behind 15 links of the results pages). The shipped-model folder holds a complete model
or none."""

import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def markdown_files() -> list:
    return sorted((REPO / "experiments" / "results").rglob("*.md")) + [REPO / "README.md"] + sorted(
        (REPO / "docs").glob("*.md"))


def relative_links(text: str) -> list:
    """The relative targets of Markdown links and images, without #anchors (not URLs, not in-page anchors)."""
    return [t.split("#")[0] for t in LINK.findall(text) if not re.match(r"[a-z]+:", t) and not t.startswith("#")]


def git(*args) -> int:
    return subprocess.run(["git", "-C", str(REPO), *args], capture_output=True).returncode


def test_the_link_finder_finds_links_and_images():
    text = "see [a](x/y.md#top), ![b](p.png), [c](https://e.org/z), [d](#here) and [e](../runs/)"
    assert relative_links(text) == ["x/y.md", "p.png", "../runs/"]


def test_every_link_of_the_results_readme_and_docs_resolves_in_a_fresh_clone():
    in_git = git("rev-parse", "--is-inside-work-tree") == 0
    bad = []
    for md in markdown_files():
        for target in relative_links(md.read_text()):
            path = (md.parent / target).resolve()
            where = f"{md.relative_to(REPO)} -> {target}"
            if not path.exists():
                bad.append(f"{where}: no such file")
            elif in_git and git("check-ignore", "-q", str(path)) == 0:
                bad.append(f"{where}: hidden by .gitignore")
            elif in_git and git("ls-files", "--error-unmatch", str(path)) != 0:
                bad.append(f"{where}: not tracked by git (commit it: a fresh clone lacks it)")
    assert not bad, "\n".join(bad)


def test_the_shipped_model_is_complete_or_absent():
    from rsmp_jax.eval.shipped import MODEL, SHIPPED, load_model

    assert (SHIPPED / "README.md").is_file()
    if not (SHIPPED / MODEL).is_file():
        assert not (SHIPPED / "config.json").exists() and "No model is installed" in (SHIPPED / "README.md").read_text()
        pytest.skip("no shipped model is installed yet")
    config, model, _, _, step = load_model(None)  # checksum and config checked
    assert (SHIPPED / "metrics-test.json").is_file() and config["name"] in (SHIPPED / "README.md").read_text()
    assert model.trainable and step > 0


def test_the_readme_and_the_summary_page_show_the_committed_records(monkeypatch):
    """`make tables` writes both from experiments/results/runs: a number typed by hand, or left stale
    after a run's record landed, fails here (rewrite them with `make tables`)."""
    from rsmp_jax.configs import load_attribute
    from rsmp_jax.eval.summary import read_block, summary_markdown

    monkeypatch.chdir(REPO)
    tables = load_attribute("experiments/map_prediction.py", "TABLES")
    for page, folder in (("README.md", "."), ("experiments/results/summary.md", "experiments/results")):
        want = summary_markdown(tables, "experiments/results/runs", out_dir=folder)
        text = (REPO / page).read_text()
        got = read_block(text) if page == "README.md" else text.split("\n\n", 1)[1]
        assert got == want, f"{page} is not what `make tables` writes from the committed records: run `make tables`"
