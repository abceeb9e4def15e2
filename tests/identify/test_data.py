"""Record files: a written record reads back exactly; bad files are refused with one line naming the defect."""

import numpy as np
import pytest

from flexcontrol.errors import InputError
from flexcontrol.identify import JointRecord, read_record

HEADER = "t,theta1,theta2,u1,u2\n"


def _rows(n=12, dt=1e-3):
    t = np.arange(n) * dt
    return np.column_stack([t, np.sin(t), np.cos(t), t, -t])


def test_round_trip(tmp_path):
    d = _rows()
    rec = JointRecord(d[:, 0], d[:, 1:3], d[:, 3:5])
    rec.to_csv(tmp_path / "r.csv")
    back = read_record(tmp_path / "r.csv")
    assert np.array_equal(back.t, rec.t) and np.array_equal(back.theta, rec.theta) and np.array_equal(back.u, rec.u)
    assert back.step == 1e-3


def _text(rows):
    return HEADER + "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows)


BAD = {
    "no header": ("0,1,2,3,4\n" * 12, "header"),
    "wrong header": ("a,b\n1,2\n", "header"),
    "header only": (HEADER, "samples"),
    "three columns": (HEADER + "0,1,2\n" * 12, "5 columns"),
    "ragged": (HEADER + "0,1,2,3,4,5\n0,1,2,3,4\n", "numbers only"),
    "text": (HEADER + "0,1,x,3,4\n", "numbers only"),
    "too short": (_text(_rows(3)), "at least"),
    "nan": (_text(np.where(np.arange(60).reshape(12, 5) == 17, np.nan, _rows())), "finite"),
    "repeated time": (_text(np.vstack([_rows()[:1], _rows()])), "increase"),
    "non-uniform": (_text(np.vstack([_rows(), _rows(1) + [0.02, 0, 0, 0, 0]])), "uniformly"),
}


@pytest.mark.parametrize("name", BAD)
def test_bad_files_refused(tmp_path, name):
    text, words = BAD[name]
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=words) as err:
        read_record(path)
    assert "\n" not in str(err.value) and "bad.csv" in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="cannot be read"):
        read_record(tmp_path / "none.csv")


def test_curvature_columns_round_trip(tmp_path):
    d = _rows()
    rec = JointRecord(d[:, 0], d[:, 1:3], d[:, 3:5], kappa=0.01 * d[:, 1:3])
    rec.to_csv(tmp_path / "k.csv")
    assert (tmp_path / "k.csv").read_text().splitlines()[0] == "t,theta1,theta2,u1,u2,kappa1,kappa2"
    back = read_record(tmp_path / "k.csv")
    assert np.array_equal(back.kappa, rec.kappa)


def test_strain_columns_need_the_gauge_offset(tmp_path):
    """strain = c kappa: a strain file reads as curvatures strain / c (to round-off, 1e-15)."""
    d = _rows()
    strain = np.column_stack([2e-4 * d[:, 1], -1e-4 * d[:, 2]])
    path = tmp_path / "s.csv"
    path.write_text("t,theta1,theta2,u1,u2,strain1,strain2\n" + "".join(
        ",".join(repr(float(v)) for v in r) + "\n" for r in np.column_stack([d, strain])))
    rec = read_record(path, gauge_offset=(5e-4, -2.5e-4))
    np.testing.assert_allclose(rec.kappa, strain / [5e-4, -2.5e-4], rtol=1e-15)
    with pytest.raises(InputError, match="strain1 needs the gauge offset") as err:
        read_record(path)
    assert "\n" not in str(err.value) and "s.csv" in str(err.value)
    with pytest.raises(InputError, match="gauge_offset"):
        read_record(path, gauge_offset=(5e-4, 0.0))


@pytest.mark.parametrize("header", ["t,theta1,theta2,u1,u2,kappa1", "t,theta1,theta2,u1,u2,strain1,kappa2"])
def test_bad_bending_columns_refused(tmp_path, header):
    path = tmp_path / "b.csv"
    path.write_text(header + "\n" + "0,1,2,3,4,5,6\n" * 12)
    with pytest.raises(InputError, match="header line"):
        read_record(path)


def test_bad_curvature_shape_refused():
    d = _rows()
    with pytest.raises(InputError, match="kappa"):
        JointRecord(d[:, 0], d[:, 1:3], d[:, 3:5], kappa=np.zeros((5, 2)))
