"""Compares the package's ctypes payloads with the layout the Rust side exports.

Usage: python check_layout.py include/nullstiff/layout.json
Exits non-zero, naming every difference, if a structure's type name, size, alignment, or any
field's name, offset, size or element type differs.
"""

import ctypes
import json
import sys

import nullstiff_rig

CTYPES = {
    "u8": ctypes.c_uint8,
    "u32": ctypes.c_uint32,
    "i32": ctypes.c_int32,
    "u64": ctypes.c_uint64,
    "f64": ctypes.c_double,
}


def element_and_shape(ctype):
    shape = []
    while hasattr(ctype, "_length_"):
        shape.append(ctype._length_)
        ctype = ctype._type_
    return ctype, shape


def main(path):
    with open(path, encoding="utf-8") as f:
        layouts = json.load(f)
    errors = []
    mine = {p.__name__: p for p in nullstiff_rig.PAYLOADS}
    theirs = [p["name"] for p in layouts["payloads"]]
    if sorted(mine) != sorted(theirs):
        errors.append(f"payloads: Python has {sorted(mine)}, Rust has {sorted(theirs)}")
    if layouts["max_joints"] != nullstiff_rig.MAX_JOINTS:
        errors.append(f"max_joints: Python {nullstiff_rig.MAX_JOINTS}, Rust {layouts['max_joints']}")
    for p in layouts["payloads"]:
        cls = mine.get(p["name"])
        if cls is None:
            continue
        name = p["name"]
        checks = [
            ("type name", cls.type_name(), p["type_name"]),
            ("role", cls.ROLE, p["role"]),
            ("size", ctypes.sizeof(cls), p["size_bytes"]),
            ("alignment", ctypes.alignment(cls), p["align_bytes"]),
            ("fields", [f[0] for f in cls._fields_], [f["name"] for f in p["fields"]]),
        ]
        for what, py, rust in checks:
            if py != rust:
                errors.append(f"{name} {what}: Python {py!r}, Rust {rust!r}")
        for (field_name, ctype), f in zip(cls._fields_, p["fields"]):
            descriptor = getattr(cls, field_name)
            element, shape = element_and_shape(ctype)
            fchecks = [
                ("offset", descriptor.offset, f["offset_bytes"]),
                ("size", descriptor.size, f["size_bytes"]),
                ("shape", shape, f["shape"]),
                ("element size", ctypes.sizeof(element), ctypes.sizeof(CTYPES[f["scalar"]])),
                ("element type", element, CTYPES[f["scalar"]]),
            ]
            for what, py, rust in fchecks:
                if py != rust:
                    errors.append(f"{name}.{field_name} {what}: Python {py!r}, Rust {rust!r}")
    for e in errors:
        print(e, file=sys.stderr)
    checked = sum(len(p["fields"]) for p in layouts["payloads"])
    print(f"{len(layouts['payloads'])} payloads, {checked} fields checked, {len(errors)} differences")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
