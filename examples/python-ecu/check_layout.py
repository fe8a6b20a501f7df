#!/usr/bin/env python3
"""Prints the sample layouts of sbw_bus.py: the layout hash and text, or (--json) every
structure's size, alignment and field offsets, for comparison with the Rust build (the test
tests/tests/python_layout.rs does that field by field).

    python3 check_layout.py          # hash, contract version, text
    python3 check_layout.py --json   # everything, machine readable
"""

import ctypes
import json
import os
import sys

sys.dont_write_bytecode = True
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import sbw_bus as sb  # noqa: E402


def describe() -> dict:
    types = {}
    for t in sb.LAYOUT_TYPES:
        types[t.__name__] = {
            "size": ctypes.sizeof(t),
            "align": ctypes.alignment(t),
            "fields": {n: getattr(t, n).offset for n, _ in t._fields_},
        }
    samples = {}
    for s in sb.SAMPLE_TYPES:
        samples[s.type_name()] = {
            "size": ctypes.sizeof(s),
            "align": ctypes.alignment(s),
            "payload_offset": s.payload.offset,
            "data_id": s.PAYLOAD.DATA_ID,
        }
    return {
        "contract_version": sb.CONTRACT_VERSION,
        "layout_hash": sb.layout_hash(),
        "layout_text": sb.layout_text(),
        "types": types,
        "samples": samples,
    }


def main() -> int:
    if "--json" in sys.argv[1:]:
        json.dump(describe(), sys.stdout)
        print()
    else:
        print(f"layout hash {sb.layout_hash():#018x}, contract version {sb.CONTRACT_VERSION}")
        print(sb.layout_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
