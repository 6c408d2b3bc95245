from mcap.reader import make_reader

from rfworld.datasets.preview import write_mcap, write_png
from rfworld.datasets.schema import read_manifest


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
