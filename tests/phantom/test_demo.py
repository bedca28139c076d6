"""The demo's simulated surgeon: where the probe is taken back after the sweep."""

import numpy as np
import pytest

from radioguide.phantom.scan import count_guided_revisits


def _sweep(peaks_cps, rng, background_cps=20.0):
    """A sweep along x (0-80 mm, 0.4 mm per 40 ms reading) over Gaussian bumps."""
    x = np.arange(0.0, 80.0, 0.4)
    aimed = np.column_stack([x, np.zeros_like(x)])
    rate = background_cps + sum(a * np.exp(-0.5 * ((x - c) / 4.0) ** 2) for c, a in peaks_cps)
    return aimed, rng.poisson(rate * 0.04)


def test_the_surgeon_returns_to_where_the_rate_peaked_hottest_first():
    rng = np.random.default_rng(0)
    aimed, counts = _sweep([(15.0, 300.0), (55.0, 600.0)], rng)
    places = count_guided_revisits(aimed, counts, 0.04, 20.0, 2)
    assert places.shape == (2, 2)
    np.testing.assert_allclose(places[:, 0], [55.0, 15.0], atol=2.0)
    # one place only when asked for one
    assert len(count_guided_revisits(aimed, counts, 0.04, 20.0, 1)) == 1


def test_a_bump_under_twice_the_background_or_too_close_is_not_revisited():
    rng = np.random.default_rng(1)
    # 100 cps: a 0.5 s window holds ~50 counts, twice that is 7 standard deviations up
    aimed, counts = _sweep([(15.0, 40.0), (55.0, 600.0)], rng, background_cps=100.0)
    places = count_guided_revisits(aimed, counts, 0.04, 100.0, 2)
    np.testing.assert_allclose(places[:, 0], [55.0], atol=2.0)
    # two bumps 12 mm apart are one place (25 mm beyond them their tails are gone)
    aimed, counts = _sweep([(40.0, 500.0), (52.0, 500.0)], rng, background_cps=100.0)
    places = count_guided_revisits(aimed, counts, 0.04, 100.0, 2, separation_mm=25.0)
    assert len(places) == 1 and 38.0 <= places[0, 0] <= 54.0
    # with a lower threshold the second place keeps the separation
    places = count_guided_revisits(aimed, counts, 0.04, 20.0, 2, separation_mm=25.0)
    assert len(places) == 2 and abs(places[0, 0] - places[1, 0]) > 25.0
    assert len(count_guided_revisits(aimed, np.zeros_like(counts), 0.04, 20.0, 2)) == 0


def test_the_demo_goes_back_to_the_hottest_place_after_its_sweep(tmp_path):
    from radioguide.phantom.demo import DemoConfig, run_demo
    from radioguide.phantom.report import write_demo_report

    cfg = DemoConfig(frames=40, width=320, height=256, seed=1, revisits=1, revisit_frames=15)
    res = run_demo(cfg)
    n = len(res.outputs)
    assert n >= 40 + 15 + 1  # the sweep, the move there, the rose
    assert [o.frame for o in res.outputs] == list(range(n))
    assert res.true_points_mm.shape == (n, 3) and res.sweep_frames == 40
    write_demo_report(res, tmp_path / "report.html")
    assert f"{n} (sweep 40, revisits {n - 40})" in (tmp_path / "report.html").read_text()
    # the rose (10 mm radius) circles a place the sweep counted high: near a source
    rose = res.true_points_mm[-15:]
    rose = rose[np.all(np.isfinite(rose), axis=1)]
    assert len(rose) >= 10
    centre = rose.mean(axis=0)
    # (the 0.5 s the rate is heard over blur a 1.6 s sweep's place by several mm: 8.3 here)
    assert min(np.linalg.norm(centre - p) for p in res.sources_surface_mm) < 12.0


def test_the_demo_writes_inputs_that_radioguide_run_redoes(tmp_path):
    import json

    from typer.testing import CliRunner

    from radioguide.cli.main import app

    runner = CliRunner()
    demo = tmp_path / "demo"
    res = runner.invoke(app, ["demo", "--out", str(demo), "--frames", "30", "--width", "320",
                              "--height", "256", "--revisits", "0", "--background-s", "0"])
    assert res.exit_code == 0, res.stderr
    for name in ("left.mp4", "right.mp4", "calibration.yaml", "marker/marker.json",
                 "counts.csv", "truth.json", "gamma_map.npz", "gamma_map.ply", "gamma_map.png"):
        assert (demo / name).stat().st_size > 0, name
    truth = json.loads((demo / "truth.json").read_text())
    assert len(truth["sources"]) == 2
    for s in truth["sources"]:  # a source lies its depth under the surface point above it
        gap = np.linalg.norm(np.subtract(s["position_mm"], s["surface_above_mm"]))
        assert gap == pytest.approx(s["depth_mm"], abs=1.0)
    res = runner.invoke(app, ["run", "--left", str(demo / "left.mp4"), "--right",
                              str(demo / "right.mp4"), "--calib", str(demo / "calibration.yaml"),
                              "--marker", str(demo / "marker" / "marker.json"), "--counts",
                              str(demo / "counts.csv"), "--out", str(tmp_path / "again")])
    assert res.exit_code == 0, res.stderr

    def frames(folder):
        return [json.loads(ln) for ln in (folder / "frames.jsonl").read_text().splitlines()]

    first, again = frames(demo), frames(tmp_path / "again")
    assert [f["counts"] for f in again] == [f["counts"] for f in first]  # every reading
    both = [(a, b) for a, b in zip(first, again, strict=True)
            if a["point_cam_mm"][0] is not None and b["point_cam_mm"][0] is not None]
    assert len(both) >= 0.8 * len(first)
    gaps = [np.linalg.norm(np.subtract(a["point_cam_mm"], b["point_cam_mm"])) for a, b in both]
    assert np.median(gaps) < 1.5  # the same session, through lossy mp4


def test_a_demo_cut_short_by_ctrl_c_raises_the_interrupt_even_before_its_first_frame():
    """The session ends as interrupted however early; the demo gives no partial result."""
    from radioguide.phantom.demo import DemoConfig, run_demo

    def ctrl_c(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_demo(DemoConfig(frames=3, width=320, height=256, revisits=0), progress=ctrl_c)
