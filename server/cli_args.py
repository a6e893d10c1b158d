"""Command-line helpers shared by the server's commands."""
from __future__ import annotations


def glue_negative_values(argv: list[str], options=("--region",)) -> list[str]:
    """``--region -50,-50,0,0`` reads to argparse as an unknown option; turn it
    into ``--region=-50,-50,0,0``."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in options and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def parse_region(text: str | None):
    """``x0,z0,x1,z1`` -> a tuple of four floats (None for None); ValueError naming the text."""
    if text is None:
        return None
    try:
        region = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--region {text!r} must be four numbers x0,z0,x1,z1") from None
    if len(region) != 4:
        raise ValueError(f"--region {text!r} must be four numbers x0,z0,x1,z1")
    return region
