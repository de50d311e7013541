"""Files in ``torch.save``'s format, written without torch: numpy arrays and plain values.

Why: every participant's checkpoint is such a file, and importing torch to write it cost each
study worker ~2 s of CPU, a tenth of a default study, when the compiled kernel needs no torch
at all. ``torch.load(path, weights_only=True)`` reads these files as it reads its own: each
array comes back as a CPU tensor of the same dtype, shape and values, and everything else as
the same value (tests/test_torch_file.py loads them with torch and compares).

The format (torch/serialization.py ``_save``): a zip archive, every record stored
uncompressed under ``archive/`` and its data aligned to 64 bytes, holding ``data.pkl`` (a
protocol-2 pickle in which a tensor is ``torch._utils._rebuild_tensor_v2(storage, offset,
size, stride, requires_grad, backward_hooks)`` and a storage is a persistent id
``("storage", torch.<Type>Storage, key, "cpu", numel)`` naming the record ``data/<key>``),
then ``.format_version``, ``.storage_alignment``, ``byteorder``, the storages, ``version``
and ``.data/serialization_id``. The pickle is written opcode by opcode here because the
standard pickler looks up every global it writes, and these name torch's.
"""

from __future__ import annotations

import hashlib
import io
import struct
import sys
import zipfile
from typing import Any

import numpy as np

ALIGNMENT = 64
_STORAGES = {np.dtype(np.float32): "FloatStorage", np.dtype(np.float64): "DoubleStorage",
             np.dtype(np.float16): "HalfStorage", np.dtype(np.int64): "LongStorage",
             np.dtype(np.int32): "IntStorage", np.dtype(np.int16): "ShortStorage",
             np.dtype(np.int8): "CharStorage", np.dtype(np.uint8): "ByteStorage",
             np.dtype(np.bool_): "BoolStorage"}

# pickle opcodes (protocol 2), from the pickle module's own table
_MARK, _STOP, _TUPLE, _DICT, _LIST = b"(", b".", b"t", b"}", b"]"
_SETITEMS, _APPENDS, _NONE, _TRUE, _FALSE = b"u", b"e", b"N", b"\x88", b"\x89"
_BININT, _LONG1, _BINFLOAT, _BINUNICODE = b"J", b"\x8a", b"G", b"X"
_GLOBAL, _REDUCE, _BINPERSID, _EMPTY_TUPLE = b"c", b"R", b"Q", b")"


class _Pickle:
    def __init__(self) -> None:
        self.out = io.BytesIO()
        self.storages: list[np.ndarray] = []

    def dump(self, obj: Any) -> bytes:
        self.out.write(b"\x80\x02")
        self.value(obj)
        self.out.write(_STOP)
        return self.out.getvalue()

    def value(self, obj: Any) -> None:
        w = self.out.write
        if obj is None:
            w(_NONE)
        elif obj is True or obj is False or isinstance(obj, np.bool_):
            w(_TRUE if obj else _FALSE)
        elif isinstance(obj, int | np.integer):
            n = int(obj)
            if -2**31 <= n < 2**31:
                w(_BININT + struct.pack("<i", n))
            else:
                raw = n.to_bytes((n.bit_length() + 8) // 8, "little", signed=True)
                if len(raw) > 255:
                    raise ValueError(f"integer too large for a checkpoint: {n}")
                w(_LONG1 + bytes([len(raw)]) + raw)
        elif isinstance(obj, float | np.floating):
            w(_BINFLOAT + struct.pack(">d", float(obj)))
        elif isinstance(obj, str):
            data = obj.encode("utf-8", "surrogatepass")
            w(_BINUNICODE + struct.pack("<I", len(data)) + data)
        elif isinstance(obj, dict):
            w(_DICT)
            if obj:
                w(_MARK)
                for key, item in obj.items():
                    self.value(key)
                    self.value(item)
                w(_SETITEMS)
        elif isinstance(obj, list):
            w(_LIST)
            if obj:
                w(_MARK)
                for item in obj:
                    self.value(item)
                w(_APPENDS)
        elif isinstance(obj, tuple):
            self.tuple(obj)
        elif isinstance(obj, np.ndarray):
            self.tensor(obj)
        else:
            raise TypeError(f"cannot write {type(obj).__name__} into a torch file")

    def tuple(self, items: tuple[Any, ...]) -> None:
        if not items:
            self.out.write(_EMPTY_TUPLE)
            return
        self.out.write(_MARK)
        for item in items:
            self.value(item)
        self.out.write(_TUPLE)

    def global_(self, module: str, name: str) -> None:
        self.out.write(_GLOBAL + f"{module}\n{name}\n".encode("ascii"))

    def tensor(self, array: np.ndarray) -> None:
        storage = _STORAGES.get(array.dtype)  # native byte order only
        if storage is None:
            raise TypeError(f"no torch storage for arrays of {array.dtype}")
        if not array.flags.c_contiguous:  # (np.ascontiguousarray would make a 0-d 1-d)
            array = array.copy(order="C")
        key = str(len(self.storages))
        self.storages.append(array)
        stride, step = [], 1  # torch's contiguous strides: a size-0 axis counts as 1
        for size in reversed(array.shape):
            stride.insert(0, step)
            step *= max(int(size), 1)
        w = self.out.write
        self.global_("torch._utils", "_rebuild_tensor_v2")
        w(_MARK)
        w(_MARK)  # the storage's persistent id
        self.value("storage")
        self.global_("torch", storage)
        self.value(key)
        self.value("cpu")
        self.value(array.size)
        w(_TUPLE + _BINPERSID)
        self.value(0)  # storage offset
        self.tuple(tuple(int(d) for d in array.shape))
        self.tuple(tuple(stride))
        self.value(False)  # requires_grad
        self.global_("collections", "OrderedDict")  # backward hooks: none
        w(_EMPTY_TUPLE + _REDUCE)
        w(_TUPLE + _REDUCE)


def dumps(obj: Any) -> bytes:
    """The bytes of a torch file holding ``obj`` (dicts, lists, tuples, str, int, float,
    bool, None and numpy arrays, nested); arrays become tensors."""
    pickle = _Pickle()
    data = pickle.dump(obj)
    records: list[tuple[str, bytes]] = [
        ("data.pkl", data), (".format_version", b"1"),
        (".storage_alignment", str(ALIGNMENT).encode()), ("byteorder", sys.byteorder.encode())]
    records += [(f"data/{key}", array.tobytes()) for key, array in enumerate(pickle.storages)]
    records.append(("version", b"3\n"))
    # torch's writer draws a random id; this one is the content's, so a file is reproducible
    digest = hashlib.sha1(b"".join(r for _, r in records)).digest()
    records.append((".data/serialization_id", str(int.from_bytes(digest[:16], "big"))
                    .zfill(40)[:40].encode()))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        for name, payload in records:
            info = zipfile.ZipInfo(f"archive/{name}", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_STORED
            start = buffer.tell() + 30 + len(info.filename.encode())  # local header's end
            pad = -(start + 4) % ALIGNMENT  # an extra field of 4 + pad bytes aligns the data
            info.extra = b"FB" + struct.pack("<H", pad) + b"Z" * pad
            archive.writestr(info, payload)
    return buffer.getvalue()
