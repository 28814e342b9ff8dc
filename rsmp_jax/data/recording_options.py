"""The options of reading your own recording, shared by `rsmp accumulate` and `rsmp predict`.

    add_recording_arguments(parser)   --protocol, --protocols, --stride, --mpcat40 and one option per
                                      field of rsmp_jax.data.mcap_io.Topics (--depth-topic, ..., --world-frame)
    recording_options(args) -> {"mapping": MapConfig fields of the protocol, "topics": Topics,
                                "stride": int, "mpcat40": bool}   (the keyword arguments of recording_maps)

Loads no JAX, so building the CLI's parser stays quick.
"""

import dataclasses

from rsmp_jax.data.mcap_io import Topics


def add_recording_arguments(parser) -> None:
    parser.add_argument("--protocol", default="cpu", help="whose mapping settings to use (default cpu)")
    parser.add_argument("--protocols", default=None, help="protocol file (default experiments/datasets.py)")
    parser.add_argument("--stride", type=int, default=1, help="use every k-th frame of the recording")
    parser.add_argument("--mpcat40", action="store_true", help="semantic images hold mpcat40 ids (Habitat/MP3D)")
    for field in dataclasses.fields(Topics):
        flag = field.name if field.name.endswith("_frame") else f"{field.name}_topic"
        parser.add_argument(f"--{flag.replace('_', '-')}", dest=f"topic_{field.name}", default=field.default,
                            metavar="FRAME" if field.name.endswith("_frame") else "TOPIC", help=f"default {field.default}")


def recording_options(args) -> dict:
    from rsmp_jax.data.plan import load_protocol

    return {"mapping": load_protocol(args.protocol, args.protocols)["mapping"],
            "topics": Topics(**{f.name: getattr(args, f"topic_{f.name}") for f in dataclasses.fields(Topics)}),
            "stride": args.stride, "mpcat40": args.mpcat40}
