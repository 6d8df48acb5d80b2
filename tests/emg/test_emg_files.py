"""Recording reader: the shared layout, CSV, and errors naming file and line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from devices.emg_files import EmgFileError, read_recording, read_session_dir
from tests.support import shared_data

DATA = shared_data.data_set(shared_data.EMG)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_session_layout(tmp_path):
    d = tmp_path / "7-1"
    d.mkdir()
    _write(d / "0.txt", "1,2,3,4,5,6,7,8,0\n-1,-2,-3,-4,-5,-6,-7,-8,0\n")
    _write(d / "1.txt", "0,0,0,0,0,0,0,9,1\n")
    recs = read_session_dir(d)
    assert [r.samples.shape for r in recs] == [(2, 8), (1, 8)]
    np.testing.assert_array_equal(recs[0].samples[1], -np.arange(1, 9))
    assert recs[1].labels.tolist() == [1] and recs[0].rate_hz == 200.0
    assert recs[0].channel_names[0] == "ch1"


def test_csv_with_header_and_label_column(tmp_path):
    p = _write(tmp_path / "a.csv", "label,left,right\n2,0.5,1e-3\n0,-1,2\n")
    r = read_recording(p, rate_hz=1000.0)
    assert r.channel_names == ("left", "right")
    np.testing.assert_array_equal(r.labels, [2, 0])
    np.testing.assert_allclose(r.samples, [[0.5, 1e-3], [-1, 2]])
    assert read_recording(p, has_label=False).n_channels == 3


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("1,2,3,4,5,6,7,8,0\n1,2,3,4,5,6,7,0\n", "line 2: 8 columns, expected 9"),
        ("1,2,3,4,5,6,7,8,0\n1,2,3,x,5,6,7,8,0\n", "line 2: column 4 is not a number: 'x'"),
        ("1,2,3,4,5,6,7,8,0\n\n1,2,3,4,5,6,7,8,nan\n", "line 3: column 9 is not finite"),
        ("1,2,3,4,5,6,7,8,0.5\n", "line 1: the label 0.5 is not a whole number"),
        ("1,2,3,4,5,6,7,8\n", "line 1: 8 columns, expected 9"),
        ("", "no samples"),
    ],
)
def test_errors_name_file_and_line(tmp_path, text, where):
    d = tmp_path / "9-2"
    d.mkdir()
    _write(d / "1.txt", text)
    with pytest.raises(EmgFileError) as exc:
        read_session_dir(d)
    msg = str(exc.value)
    assert str(d / "1.txt") in msg and where in msg
    assert "\n" not in msg


def test_missing_folder_and_files(tmp_path):
    with pytest.raises(EmgFileError, match="not a session folder"):
        read_session_dir(tmp_path / "nope")
    with pytest.raises(EmgFileError, match="none of 0.txt"):
        read_session_dir(tmp_path)


@shared_data.needs(shared_data.EMG)
def test_reads_the_shared_data():
    recs = read_session_dir(DATA / "12345-1")
    assert len(recs) == 3
    assert all(r.n_channels == 8 for r in recs)
    assert set(np.unique(recs[1].labels)) == {0, 1}
    assert set(np.unique(recs[2].labels)) == {0, 2}
    assert 50 < recs[0].duration_s < 70  # about one minute at 200 Hz
    assert np.abs(recs[1].samples).max() <= 128  # signed 8-bit
