"""The animation frames: size, clock, legend, roles, links, scans, coverage and contact rings."""

import numpy as np
from PIL import Image

from chainscout.simulation.render import (
    BAR_H,
    MIN_SIDE,
    PALETTE,
    Frame,
    frame_image,
    write_animation,
)

RES = 0.1


def frame(t=1.0, contacts=(), link_ok=(True,), covered=False, monitors=(True, False, False)):
    known = np.zeros((60, 60), np.int8)
    known[:, 40] = 100
    known[50:, :] = -1
    cov = np.zeros((60, 60), bool)
    if covered:
        cov[5:20, 5:20] = True
    poses = np.array([[1.0, 1.0, 0.0], [2.0, 2.0, 0.5], [3.0, 2.5, 0.0]])
    return Frame(
        t,
        known,
        poses,
        np.array(monitors),
        np.array([[3.0, 4.0, 0.15]]),
        scans=(np.empty((0, 2)), np.array([[3.95, 2.0], [3.95, 2.1]]), np.empty((0, 2))),
        links=np.array([[0, 1]] * len(link_ok)).reshape(-1, 2),
        link_ok=np.array(link_ok, bool),
        covered=cov,
        contacts=np.array(contacts, float).reshape(-1, 3),
    )


def image(f, scale=8):
    return frame_image(f, f.poses[None, :, :2], RES, (0.0, 0.0), 0.12, scale)


def has(img, name, region=None):
    sub = img if region is None else img[region]
    return bool(np.all(sub == PALETTE[name], axis=-1).any())


def map_panel(img):
    return (slice(BAR_H, BAR_H + 480), slice(0, 480))


def legend_column(img):
    return (slice(BAR_H, None), slice(490, None))


def test_written_gif_is_at_least_480_px_and_its_clock_runs(tmp_path):
    frames = [frame(t=0.5 * k) for k in range(12)]
    p = write_animation(tmp_path / "a.gif", frames, RES, (0.0, 0.0), 0.12, max_frames=5)
    with Image.open(p) as im:
        assert im.n_frames == 5
        assert min(im.size) >= MIN_SIDE
        im.seek(0)
        first = np.array(im.convert("RGB"))
        im.seek(im.n_frames - 1)
        last = np.array(im.convert("RGB"))
    assert first.shape == last.shape and min(first.shape[:2]) >= 480
    # the clock bar changes (0.0 s -> 5.5 s), and the colours come through exactly
    assert not np.array_equal(first[:BAR_H], last[:BAR_H])
    assert has(first, "leader") and has(first, "monitor")
    # everything below the bar on the right is the legend, the same in both frames
    assert np.array_equal(first[BAR_H:, 500:], last[BAR_H:, 500:])


def test_legend_shows_every_role_and_mark():
    img = image(frame())
    for name in ("leader", "follower", "monitor", "scan", "link ok", "link lost", "covered"):
        assert has(img, name, legend_column(img)), name
    assert has(img, "contact", legend_column(img)) and has(img, "obstacle", legend_column(img))
    # and the legend's text is drawn in the text colour
    assert np.all(img[legend_column(img)] == PALETTE["text"], axis=-1).sum() > 300


def test_roles_scans_and_coverage_in_the_map_panel():
    img = image(frame(covered=True))
    panel = map_panel(img)
    # robot 0 is a monitor, 1 a follower, 2 the leader
    assert has(img, "monitor", panel) and has(img, "follower", panel)
    assert has(img, "leader", panel) and has(img, "scan", panel)
    assert has(img, "covered", panel) and has(img, "obstacle", panel)
    assert not has(image(frame(covered=False)), "covered", panel)
    # the leader's pixels are where it stands: (3.0, 2.5) m at 8 px per 0.1 m cell (left of
    # its centre: its heading tick points right)
    r, c = BAR_H + 480 - 200, 240
    assert np.all(img[r - 2 : r + 3, c - 7 : c - 2] == PALETTE["leader"])


def test_links_coloured_by_whether_they_hold():
    ok = image(frame(link_ok=(True,)))
    lost = image(frame(link_ok=(False,)))
    panel = map_panel(ok)
    assert has(ok, "link ok", panel) and not has(ok, "link lost", panel)
    assert has(lost, "link lost", panel) and not has(lost, "link ok", panel)


def test_contact_ring_drawn_when_a_contact_is_in_the_frame():
    quiet = image(frame(t=5.0))
    hit = image(frame(t=5.0, contacts=[(4.5, 2.0, 2.0)]))
    old = image(frame(t=5.0, contacts=[(1.0, 2.0, 2.0)]))
    panel = map_panel(quiet)
    assert not has(quiet, "contact", panel) and not has(quiet, "past contact", panel)
    assert has(hit, "contact", panel)
    # a contact longer ago than 2 s stays marked, faded
    assert has(old, "past contact", panel) and not has(old, "contact", panel)
    # the ring is round the place: (2.0, 2.0) m -> row 30 + 480 - 160, column 160
    ring = np.all(hit == PALETTE["contact"], axis=-1)
    rr, cc = np.nonzero(ring[panel])
    assert abs(rr.mean() - (480 - 160)) < 2 and abs(cc.mean() - 160) < 2


def test_a_mission_records_what_the_frames_show(tmp_path):
    from chainscout.simulation.mission import Mission
    from chainscout.simulation.scenario import resolve_scenario

    sc = resolve_scenario("demo").with_overrides(sim={"max_time": 6.0})
    m = Mission(sc)
    m.run()
    f0, f1 = m.frames[0], m.frames[-1]
    assert len(f1.scans) == m.n and all(len(s) > 10 for s in f1.scans)
    # the tail stands as a monitor within the first seconds: its link to robot 1 is drawn
    assert f1.monitors[0] and [0, 1] in f1.links.tolist()
    # the monitor's sweep: nothing before it stood, then only growing
    sums = [f.covered.sum() for f in m.frames]
    assert f0.covered.sum() == 0 and sums[-1] > 100
    assert all(b >= a for a, b in zip(sums, sums[1:], strict=False))
    files = m.write_outputs(tmp_path)
    with Image.open(files["animation"]) as im:
        assert min(im.size) >= MIN_SIDE and im.n_frames >= 2
