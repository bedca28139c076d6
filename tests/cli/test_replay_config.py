"""The pipeline settings a replay takes from a recorded session's ``session.json``."""

from radioguide.cli.replay import replay_config


def test_a_session_replays_with_the_stereo_it_was_recorded_with():
    now = replay_config({"tbr": 3.0, "background_cps": 12.5, "surface_async": True,
                         "stereo_symmetric": True})
    assert now.tbr == 3.0 and now.background_cps == 12.5 and now.stereo.symmetric
    # recorded before the key existed: the stereo was matched one way
    before = replay_config({"tbr": 2.0, "background_cps": None, "surface_async": True})
    assert before.background_cps is None and not before.stereo.symmetric
