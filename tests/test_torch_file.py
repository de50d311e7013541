"""av_agent.torch_file writes torch.save's format without torch: torch.load reads every value
back, arrays as tensors of the same dtype, shape and values."""

from __future__ import annotations

import io
import math
import zipfile

import numpy as np
import pytest
import torch

from av_agent import torch_file

VALUE = {
    "format": "moodcross.test/1",
    "config": {"gamma": 0.9, "hidden": 32, "names": ["unaware", "aware"], "empty": {},
               "nested": (1, (2.5, None), ()), "none": [], "flag": True, "off": False},
    "floats": [1.5, -0.0, math.inf, -math.inf, 1e-300, 5e-324],
    "ints": [0, -1, 2**31 - 1, -2**31, 2**31, -2**31 - 1, 2**64 - 1, 2**127 + 3, -2**100,
             np.int64(7), np.uint64(2**64 - 1)],
    "text": "ünïcode \u2603",
    "numpy_bool": np.bool_(True),
    "f32": np.arange(12, dtype=np.float32).reshape(3, 4) / 7,
    "f64": np.array([1.0, -2.0, np.pi]),
    "f16": np.array([0.5, 65504.0], np.float16),
    "i64": np.arange(-3, 5),
    "i32": np.array([7, -8], np.int32),
    "i16": np.array([1], np.int16),
    "i8": np.array([-128, 127], np.int8),
    "u8": np.array([0, 255], np.uint8),
    "bool": np.array([[True, False], [False, True]]),
    "scalar": np.array(3.25, np.float32),
    "empty": np.zeros((0, 3), np.float32),
    "empty_inner": np.zeros((3, 0)),
    "transposed": np.arange(6, dtype=np.float32).reshape(2, 3).T,
    "sliced": np.arange(20, dtype=np.int64)[::3],
}


def _check(loaded, expected, where="value") -> None:
    if isinstance(expected, np.ndarray):
        assert isinstance(loaded, torch.Tensor), where
        assert loaded.numpy().dtype == expected.dtype, where
        assert loaded.shape == expected.shape, where
        assert loaded.is_contiguous(), where
        np.testing.assert_array_equal(loaded.numpy(), expected, err_msg=where)
    elif isinstance(expected, dict):
        assert isinstance(loaded, dict) and list(loaded) == list(expected), where
        for key in expected:
            _check(loaded[key], expected[key], f"{where}[{key!r}]")
    elif isinstance(expected, list | tuple):
        assert type(loaded) is type(expected) and len(loaded) == len(expected), where
        for i, (a, b) in enumerate(zip(loaded, expected, strict=True)):
            _check(a, b, f"{where}[{i}]")
    elif isinstance(expected, float) and math.isnan(expected):
        assert math.isnan(loaded), where
    elif isinstance(expected, float):
        assert type(loaded) is float and loaded == expected, where
        assert math.copysign(1, loaded) == math.copysign(1, expected), where
    else:
        assert loaded == expected and type(loaded) is type(expected.item() if isinstance(
            expected, np.generic) else expected), where


@pytest.mark.parametrize("mmap", [False, True])
def test_torch_loads_every_value_back(tmp_path, mmap) -> None:
    path = tmp_path / "value.pt"
    path.write_bytes(torch_file.dumps({**VALUE, "nan": math.nan}))
    loaded = torch.load(path, weights_only=True, mmap=mmap)
    assert math.isnan(loaded.pop("nan"))
    _check(loaded, VALUE)


def test_the_file_is_laid_out_as_torch_writes_it(tmp_path) -> None:
    ours = zipfile.ZipFile(_write(tmp_path / "ours.pt", torch_file.dumps(VALUE)))
    buffer = io.BytesIO()  # as the checkpoint is written: torch names a file's archive after it
    torch.save({k: torch.from_numpy(v.copy()) if isinstance(v, np.ndarray) else v
                for k, v in VALUE.items()}, buffer)
    theirs = zipfile.ZipFile(buffer)
    assert ours.namelist() == theirs.namelist()
    for name in ("archive/.format_version", "archive/.storage_alignment", "archive/byteorder",
                 "archive/version"):
        assert ours.read(name) == theirs.read(name), name
    for info in ours.infolist():
        assert info.compress_type == zipfile.ZIP_STORED
        if info.filename.startswith("archive/data/"):
            with open(tmp_path / "ours.pt", "rb") as fh:
                fh.seek(info.header_offset + 26)
                name_len, extra_len = np.frombuffer(fh.read(4), "<u2")
            assert (info.header_offset + 30 + name_len + extra_len) % 64 == 0, info.filename


def test_the_same_value_gives_the_same_bytes() -> None:
    assert torch_file.dumps(VALUE) == torch_file.dumps(dict(VALUE))
    assert torch_file.dumps(VALUE) != torch_file.dumps({**VALUE, "text": "other"})


@pytest.mark.parametrize("bad", [object(), {1, 2}, np.array(["a"]), np.array([1j])])
def test_what_torch_files_cannot_hold_is_refused(bad) -> None:
    with pytest.raises(TypeError):
        torch_file.dumps({"x": bad})


def _write(path, data: bytes):
    path.write_bytes(data)
    return path
