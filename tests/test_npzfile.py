"""Untrusted .npz files: every member checked before its data is read."""

import io
import warnings
import zipfile

import numpy as np
import pytest

from vsynth.errors import InvalidInput
from vsynth.npzfile import read_npz

X = np.arange(10.0).reshape(5, 2)


def _member(array) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, array)
    return buf.getvalue()


def _zip(path, **members):
    with zipfile.ZipFile(path, "w") as z:
        for key, data in members.items():
            z.writestr(f"{key}.npy", data)
    return path


def test_valid_members_come_back_native_and_equal(tmp_path):
    np.savez(tmp_path / "a.npz", x_i=X, f=np.asfortranarray(X), be=X.astype(">f4"), n=np.arange(3, dtype=np.uint8))
    got = read_npz(str(tmp_path / "a.npz"))
    assert np.array_equal(got["x_i"], X) and np.array_equal(got["f"], X) and np.array_equal(got["be"], X)
    assert got["be"].dtype == np.float32 and got["be"].dtype.isnative and got["n"].dtype == np.uint8


@pytest.mark.parametrize(
    ("array", "what"),
    [
        (X.astype(complex), "complex numbers"),
        (np.array(["a", "b"]), "strings"),
        (np.array([b"a"]), "bytes"),
        (np.ones(3, bool), "booleans"),
        (np.array(["2020-01-01"], dtype="datetime64[D]"), "datetimes"),
        (np.array([1, "a"], dtype=object), "Python objects"),
        (np.zeros(2, dtype=[("a", "f4")]), "raw or structured records"),
    ],
)
def test_anything_but_real_numbers_is_refused_by_key(tmp_path, array, what):
    np.savez(tmp_path / "a.npz", x_i=array)
    with pytest.raises(
        InvalidInput, match=rf"^a\.npz: x_i: expected an array of integers or floating point numbers, got {what}$"
    ):
        read_npz(str(tmp_path / "a.npz"))


def test_allowed_kinds_per_key(tmp_path):
    np.savez(tmp_path / "a.npz", mask=np.ones(3, bool))
    assert read_npz(str(tmp_path / "a.npz"), kinds={"mask": "b"})["mask"].all()


def test_headers_are_checked_before_data_is_read(tmp_path):
    huge = _member(X).replace(b"(5, 2)", b"(999999999999, 2)")
    with pytest.raises(InvalidInput, match=r"x_i: declares shape \(999999999999, 2\) .* over the"):
        read_npz(str(_zip(tmp_path / "h.npz", x_i=huge)))
    beyond = _member(X).replace(b"(5, 2)", b"(50, 2)")
    with pytest.raises(InvalidInput, match=r"x_i: declares shape \(50, 2\) \(800 bytes\) but holds \d+"):
        read_npz(str(_zip(tmp_path / "b.npz", x_i=beyond)))
    corrupt = bytearray(_member(X))
    corrupt[20:30] = b"((((((((((("[:10]
    with pytest.raises(InvalidInput, match="x_i: not a valid .npy member"):
        read_npz(str(_zip(tmp_path / "c.npz", x_i=bytes(corrupt))))
    with pytest.raises(InvalidInput, match="x_i: not a valid .npy member"):
        read_npz(str(_zip(tmp_path / "e.npz", x_i=b"")))


def test_files_that_are_not_npz(tmp_path):
    np.save(tmp_path / "a.npy", X)
    with pytest.raises(InvalidInput, match=r"a\.npy: a \.npy array, not an \.npz archive$"):
        read_npz(str(tmp_path / "a.npy"))
    (tmp_path / "t.npz").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(InvalidInput, match="not an .npz archive"):
        read_npz(str(tmp_path / "t.npz"))
    with pytest.raises(InvalidInput, match="is a directory"):
        read_npz(str(tmp_path))
    with pytest.raises(InvalidInput, match="no such file"):
        read_npz(str(tmp_path / "missing.npz"))


def test_a_name_twice_in_the_archive_is_refused(tmp_path):
    path = tmp_path / "twice.npz"
    with zipfile.ZipFile(path, "w") as z:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # zipfile warns of the duplicate name
            z.writestr("x_i.npy", _member(X))
            z.writestr("x_i.npy", _member(X + 1))
    with pytest.raises(InvalidInput, match="x_i: appears twice in the archive"):
        read_npz(str(path))
