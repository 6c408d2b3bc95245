"""float16 log-power storage: the error it adds against float32 power stays within the stated bound,
and a corpus stored so reads back as power through every reader."""

import h5py
import numpy as np
import pytest

from rfworld.datasets.reader import RadarClipDataset
from rfworld.datasets.schema import FLOAT16_DB_ERROR, FLOAT16_MIN_POWER_W, read_manifest
from rfworld.datasets.sequence import encode_power, read_power
from rfworld.datasets.validate import validate_corpus
from rfworld.errors import InputError
from rfworld.pipeline import CorpusConfig, generate_corpus


def test_float16_log_power_error_is_within_the_bound(tmp_path):
    rng = np.random.default_rng(0)
    power = 10 ** rng.uniform(np.log10(FLOAT16_MIN_POWER_W), 0, 200_000)  # -250 .. 0 dB
    power = np.concatenate([power, [0.0, FLOAT16_MIN_POWER_W, 1.0]])
    with h5py.File(tmp_path / "x.h5", "w") as f:
        ds = f.create_dataset("p", data=encode_power(power, "float16"))
        ds.attrs["storage"] = "float16"
        back = read_power(f["p"])
    assert back.dtype == np.float32
    assert back[-3] == 0.0  # no power stays no power
    err_db = np.abs(10 * np.log10(back[:-3] / power[:-3]))
    assert err_db.max() <= FLOAT16_DB_ERROR * 1.001  # float32 decoding adds ~1e-6 dB
    assert err_db.max() > FLOAT16_DB_ERROR / 2  # and the bound is tight, not loose


def test_float16_heatmaps_read_as_the_power_formula_gives_for_every_bit_pattern(tmp_path):
    """The reader looks float16 dB up in a table: every one of the 65,536 values (with -inf,
    +inf and NaN) reads as 10^(x / 10) computed in float32, bit for bit."""
    db = np.arange(65536, dtype=np.uint32).astype(np.uint16).view(np.float16).reshape(16, 64, 64)
    with h5py.File(tmp_path / "s.h5", "w") as f:
        f.create_dataset("h", data=db).attrs["storage"] = "float16"
    with h5py.File(tmp_path / "s.h5", "r") as f:
        got, part = read_power(f["h"]), read_power(f["h"], np.s_[3:5])
    with np.errstate(invalid="ignore", over="ignore"):
        want = np.power(np.float32(10.0), db.astype(np.float32) / np.float32(10.0))
    assert got.dtype == np.float32 and got.shape == db.shape
    assert np.array_equal(got.view(np.uint32), want.view(np.uint32))
    assert np.array_equal(part.view(np.uint32), want[3:5].view(np.uint32))
    assert got[db == -np.inf].max() == 0.0


def test_float16_corpus_reads_back_as_power(tmp_path):
    base = dict(rooms=2, subjects=2, duration_s=2.0, max_people=1)
    full = generate_corpus(tmp_path / "f32", CorpusConfig(**base), progress=False)
    half = generate_corpus(
        tmp_path / "f16", CorpusConfig(**base, storage="float16"), progress=False
    )
    assert validate_corpus(half).ok
    entry = read_manifest(half)["sequences"][0]
    with h5py.File(half / entry["file"]) as f:
        assert f["radar/horizontal"].dtype == np.float16
    a = RadarClipDataset(full, split="train", clip_len=20)[0]["horizontal"].numpy()
    b = RadarClipDataset(half, split="train", clip_len=20)[0]["horizontal"].numpy()
    assert b.dtype == np.float32
    lit = a >= FLOAT16_MIN_POWER_W
    assert np.abs(10 * np.log10(b[lit] / a[lit])).max() <= FLOAT16_DB_ERROR * 1.001
    assert (b[a == 0] == 0).all()
    size = {
        k: sum(p.stat().st_size for p in (tmp_path / k / "sequences").iterdir())
        for k in ("f32", "f16")
    }
    assert size["f16"] < 0.75 * size["f32"]


def test_unknown_storage_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="storage int8: choose one of"):
        generate_corpus(tmp_path / "x", CorpusConfig(storage="int8"), progress=False)
    assert not (tmp_path / "x").exists()


def test_a_corpus_from_before_the_storage_field_still_resumes(tmp_path):
    import json

    cfg = CorpusConfig(rooms=2, subjects=2, duration_s=1.0, rays_azimuth=16, rays_elevation=8)
    out = generate_corpus(tmp_path / "c", cfg, progress=False)
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["config"]["storage"]  # as written before the field existed
    (out / "manifest.json").write_text(json.dumps(manifest))
    generate_corpus(out, cfg, progress=False, resume=True)  # same config: resumes
    with pytest.raises(InputError, match="another config"):
        generate_corpus(out, CorpusConfig(**{**cfg.__dict__, "storage": "float16"}), progress=False)


def test_complex_field_corpus_stores_the_phase_beside_the_power(tmp_path):
    cfg = CorpusConfig(
        rooms=2, subjects=2, duration_s=1.0, rays_azimuth=16, rays_elevation=8, complex_field=True
    )
    out = generate_corpus(tmp_path / "c", cfg, progress=False)
    assert validate_corpus(out).ok
    item = RadarClipDataset(out, split="train", clip_len=10)[0]
    z, power = item["field_horizontal"].numpy(), item["horizontal"].numpy()
    assert z.dtype == np.complex64 and z.shape == power.shape
    np.testing.assert_allclose(np.abs(z) ** 2, power, rtol=1e-4, atol=1e-20)
    assert np.ptp(np.angle(z[:, power[0] > 0])) > 1.0  # phases, not a constant
    plain = generate_corpus(
        tmp_path / "p", CorpusConfig(**{**cfg.__dict__, "complex_field": False}), progress=False
    )
    assert "field_horizontal" not in RadarClipDataset(plain, split="train", clip_len=10)[0]
