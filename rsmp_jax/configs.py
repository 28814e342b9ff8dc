"""Config files: Python files that return plain data, `FILE.py:ARG` -> dict.

A config file (experiments/*.py) defines `get_config(arg)` (or another named attribute) and is run
with its own folder on `sys.path`, so configs can share a module beside them
(experiments/map_prediction.py); such sibling modules are imported afresh for every load, so two
folders that each hold a `map_prediction.py` never see each other's (nor a module of that name imported from
anywhere else). What comes back is plain JSON-able data; tuples become lists, as in
a run directory's config.json. A missing file or attribute, or a KeyError / ValueError raised by
get_config (an unknown name), is a UserError naming the spec; so is a file that is not valid Python,
and any other exception raised while the file runs or get_config does (an import of a missing
module, a typo): one line naming the file, the line and the exception.
"""

import importlib.util
import json
import sys
from pathlib import Path

from rsmp_jax.errors import UserError

REPOSITORY = Path(__file__).resolve().parents[1]


def load_attribute(path, name: str):
    """Run the Python file `path` (its folder on sys.path) -> its attribute `name`."""
    file = Path(path)
    if file.suffix != ".py" or not file.is_file():
        raise UserError(f"{path}: no such config file (expected experiments/NAME.py[:VARIANT])")
    module_spec = importlib.util.spec_from_file_location(f"rsmp_config_{file.stem}", file)
    module = importlib.util.module_from_spec(module_spec)
    folder = file.parent.resolve()
    # a module of a sibling's name already imported from elsewhere would shadow the sibling: set it aside
    shadowing = {n: sys.modules.pop(n) for n in {p.stem for p in folder.glob("*.py")} if n in sys.modules}
    before = set(sys.modules)
    sys.path.insert(0, str(folder))
    try:
        module_spec.loader.exec_module(module)
    except SyntaxError as err:
        raise UserError(f"{path}:{err.lineno}: not valid Python ({err.msg})") from None
    except Exception as err:  # noqa: BLE001 - whatever the user's file raises is its error, in one line
        raise UserError(raised_in(path, err)) from None
    finally:
        sys.path.pop(0)
        _forget_modules_from(folder, set(sys.modules) - before)
        sys.modules.update(shadowing)
    if not hasattr(module, name):
        raise UserError(f"{path}: defines no {name}")
    return getattr(module, name)


def raised_in(path, err: Exception, doing: str = "running it") -> str:
    """'FILE:LINE: DOING raised TYPE: MESSAGE', LINE the deepest frame of the traceback in FILE."""
    file, line = Path(path).resolve(), None
    frame = err.__traceback__
    while frame is not None:
        if Path(frame.tb_frame.f_code.co_filename).resolve() == file:
            line = frame.tb_lineno
        frame = frame.tb_next
    return f"{path}{'' if line is None else f':{line}'}: {doing} raised {type(err).__name__}: {err}"


def _forget_modules_from(folder: Path, names) -> None:
    """Drop from sys.modules those of `names` imported from `folder` (a config's sibling modules)."""
    for name in names:
        source = getattr(sys.modules[name], "__file__", None)
        if source is not None and Path(source).resolve().parent == folder:
            del sys.modules[name]


def load_config(spec: str, default_arg=None, where=None):
    """'experiments/cpu.py:m5' -> get_config('m5') as plain data; no ':ARG' calls get_config(default_arg).

    `where` prefixes the message of an unknown name (default: the spec itself).
    """
    path, _, arg = str(spec).partition(":")
    get_config = load_attribute(path, "get_config")
    try:
        config = get_config(arg or default_arg)
    except UserError:
        raise
    except (KeyError, ValueError) as err:
        raise UserError(f"{where or spec}: {err.args[0] if err.args else err}") from None
    except Exception as err:  # noqa: BLE001 - as for the file itself
        raise UserError(raised_in(path, err, f"get_config({arg or default_arg!r})")) from None
    try:
        return json.loads(json.dumps(config))
    except (TypeError, ValueError) as err:
        raise UserError(f"{spec}: get_config must return plain data (dict, list, str, number, bool): {err}") from None


def first_difference(there, here, labels=("here", "in the new config"), prefix: str = "") -> str:
    """'key.sub: THERE_VALUE here, HERE_VALUE in the new config' for the first (sorted) key at which two
    nested dicts differ (a missing key reads '<missing>'); call it only on unequal values."""
    if isinstance(there, dict) and isinstance(here, dict):
        for key in sorted(set(there) | set(here)):
            a, b = there.get(key, "<missing>"), here.get(key, "<missing>")
            if a != b:
                return first_difference(a, b, labels, f"{prefix}{key}.")
    return f"{prefix[:-1]}: {there!r} {labels[0]}, {here!r} {labels[1]}"


def experiments_file(name: str) -> Path:
    """experiments/NAME in the working directory if there is one, else the repository's own."""
    here = Path("experiments") / name
    return here if here.is_file() else REPOSITORY / "experiments" / name
