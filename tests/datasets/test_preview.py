import numpy as np
from mcap.reader import make_reader

from rfworld.datasets.preview import write_mcap, write_png
from rfworld.datasets.schema import SKELETON_EDGES, read_manifest


def test_mcap_has_every_topic_once_per_frame_in_time_order(tiny_corpus, tmp_path):
    entry = read_manifest(tiny_corpus)["sequences"][0]
    out = tmp_path / "seq.mcap"
    n = write_mcap(tiny_corpus, entry["id"], out)
    frames = entry["frames"]
    assert n == 4 * frames
    with open(out, "rb") as f:
        reader = make_reader(f)
        topics, times = {}, []
        for schema, channel, message in reader.iter_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
            times.append(message.log_time)
            if channel.topic == "/radar/horizontal":
                assert schema.name == "foxglove.RawImage"
        assert topics == {
            t: frames for t in ("/radar/horizontal", "/radar/vertical", "/skeleton", "/labels")
        }
        assert times == sorted(times)
        assert any(m.name == "rfworld" for m in reader.iter_metadata())


def test_png_summary_is_a_png(tiny_corpus, tmp_path):
    entry = read_manifest(tiny_corpus)["sequences"][0]
    out = tmp_path / "x.png"
    frame = write_png(tiny_corpus, entry["id"], out)
    assert frame == entry["frames"] // 2
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_png_summary_has_metric_axes_a_db_colour_bar_and_the_skeleton(tiny_corpus):
    """The summary's panels span the grids' extents in metres with labelled axes, share one
    colour bar in dB, and draw each present person's bones where the labels project."""
    import h5py

    from rfworld.datasets.preview import preview_figure

    manifest = read_manifest(tiny_corpus)
    entry = manifest["sequences"][0]
    with h5py.File(tiny_corpus / entry["file"]) as f:
        fig = preview_figure(manifest, f, 3)
        kp, present = f["labels/keypoints"][3], f["labels/present"][3]
    panels, bar = fig.axes[:4], fig.axes[4]
    (d0, d1), (x0, x1) = manifest["grids"]["horizontal"]["extent_m"]
    assert panels[0].get_xlabel() == "azimuth x [m]" and panels[0].get_ylabel() == "depth [m]"
    assert panels[2].get_xlabel() == "depth [m]" and panels[2].get_ylabel() == "elevation z [m]"
    assert panels[0].images[0].get_extent() == [x0, x1, d0, d1]
    assert "dB" in bar.get_ylabel()
    assert all(len(ax.lines) == len(SKELETON_EDGES) * present.sum() > 0 for ax in panels)
    # The first bone of the first person sits on its keypoints' horizontal projection.
    x, y, z = kp[np.flatnonzero(present)[0]].T
    a, b = SKELETON_EDGES[0]
    np.testing.assert_allclose(panels[0].lines[0].get_xdata(), [x[a], x[b]])
    np.testing.assert_allclose(panels[0].lines[0].get_ydata(), np.hypot(y, z)[[a, b]])


def test_mcap_labels_carry_the_vital_signs(tiny_corpus, tmp_path):
    import json

    import h5py

    entry = read_manifest(tiny_corpus)["sequences"][0]
    out = tmp_path / "seq.mcap"
    write_mcap(tiny_corpus, entry["id"], out)
    with h5py.File(tiny_corpus / entry["file"]) as f:
        chest = f["labels/chest_displacement_m"][()]
        rate = f["labels/breathing_rate_bpm"][()]
    with open(out, "rb") as f:
        labels = [
            json.loads(m.data) for _, c, m in make_reader(f).iter_messages() if c.topic == "/labels"
        ]
    for t, msg in enumerate(labels):
        for p, person in enumerate(msg["people"]):
            assert person["chest_displacement_m"] == float(chest[t, p])
            assert person["breathing_rate_bpm"] == float(rate[t, p])
    assert 0 < chest.max() < 0.05
