"""The slice cut in time: a sphere about a centre that follows the eye in steps, crossfading."""
import numpy as np
import pytest

from shared.render.slice_cut import SliceCut, follow_eye

R, STEP, DUR = 50.0, 2.5, 0.4


def test_share_is_the_ramp_about_each_centre_mixed_by_t():
    cut = SliceCut(R, 0.0, (0, 0, 0), (10, 0, 0), 0.25)
    p = np.array([[-45.0, 0, 0], [55.0, 0, 0], [0.0, 0, 55], [0.0, 0, 30]])
    # beyond the new sphere only, the old only, both (|(0,0,55) - (10,0,0)| = 55.9), neither
    assert list(cut.share(p)) == pytest.approx([0.25, 0.75, 1.0, 0.0])
    ramp = SliceCut.by_distance((0, 0, 0), 40.0, 20.0)
    assert list(ramp.share([[0, 0, 30], [0, 0, 50], [0, 0, 70]])) == pytest.approx([0.0, 0.5, 1.0])
    with pytest.raises(ValueError, match="t"):
        SliceCut(R, 0.0, (0, 0, 0), (0, 0, 0), 1.5)
    with pytest.raises(ValueError, match="new"):
        SliceCut(R, 0.0, (0, 0, 0), (0, np.nan, 0), 1.0)


def test_a_still_eye_has_one_settled_cut():
    cut, state = follow_eye(None, (1, 2, 3), R, STEP, DUR, 0.0)
    assert cut.t == 1.0 and cut.new == (1, 2, 3) and cut.width == 0.0 and cut.start == R
    for now in (0.1, 5.0):
        cut, state = follow_eye(state, (1, 2, 3), R, STEP, DUR, now)
        assert cut.t == 1.0 and cut.new == (1, 2, 3)


def test_the_centre_follows_in_steps_and_fades_over_the_duration():
    _, state = follow_eye(None, (0, 0, 0), R, STEP, DUR, 0.0)
    # a move under half a step: nothing changes (hysteresis)
    cut, state = follow_eye(state, (0, 0, 1.0), R, STEP, DUR, 1.0)
    assert cut.t == 1.0 and cut.new == (0, 0, 0)
    # past half a step: the centre moves to the eye, the old sphere still shows
    cut, state = follow_eye(state, (0, 0, 1.5), R, STEP, DUR, 2.0)
    assert cut.t == 0.0 and cut.old == (0, 0, 0) and cut.new == (0, 0, 1.5)
    cut, state = follow_eye(state, (0, 0, 1.5), R, STEP, DUR, 2.2)
    assert cut.t == pytest.approx(0.5)
    cut, state = follow_eye(state, (0, 0, 1.5), R, STEP, DUR, 2.5)
    assert cut.t == 1.0 and cut.new == (0, 0, 1.5)


def test_a_fast_eye_ends_each_fade_by_moving_and_keeps_both_centres_near():
    """At 40 m/s (0.4 m a frame at 100 frames a second, and 2.4 m a frame at 5) no fade ends by
    time; each ends as the eye gets a step from its centre, and every centre with a weight stays
    within two steps of the eye, inside the band."""
    for move, dt in ((0.4, 0.01), (2.4, 0.2)):
        state = None
        for i in range(60):
            eye = (0.0, 0.0, move * i)
            cut, state = follow_eye(state, eye, R, STEP, DUR, i * dt)
            assert np.linalg.norm(np.subtract(eye, cut.new)) <= 2 * STEP + 1e-9
            if cut.t < 1.0:
                assert np.linalg.norm(np.subtract(eye, cut.old)) <= 2 * STEP + 1e-9
    state, ts = None, []
    for i in range(60):
        cut, state = follow_eye(state, (0.0, 0.0, 0.4 * i), R, STEP, DUR, i * 0.01)
        ts.append(cut.t)
    assert min(ts) == 0.0 and 0.0 < np.mean(ts) < 1.0
    # the share at a point never jumps by more than the eye's move over a step allows
    shares = []
    state = None
    p = np.array([[0.0, 0.0, 60.0]])
    for i in range(200):
        cut, state = follow_eye(state, (0.0, 0.0, 0.1 * i), R, STEP, DUR, i * 0.01)
        shares.append(float(cut.share(p)[0]))
    assert np.abs(np.diff(shares)).max() <= 0.1 / STEP + 1e-6


def test_a_clock_that_goes_back_keeps_the_fade_where_it_was():
    _, state = follow_eye(None, (0, 0, 0), R, STEP, DUR, 1000.0)
    cut, state = follow_eye(state, (0, 0, 1.5), R, STEP, DUR, 1000.0)   # a fade begins
    assert cut.t == 0.0
    cut, state = follow_eye(state, (0, 0, 1.5), R, STEP, DUR, 1000.0 + DUR / 2)
    assert cut.t == pytest.approx(0.5)
    cut, state = follow_eye(state, (0, 0, 1.5), R, STEP, DUR, 5.0)      # another clock, far behind
    assert cut.t == pytest.approx(0.5)
    cut, state = follow_eye(state, (0, 0, 1.5), R, STEP, DUR, 5.0 + DUR / 2)
    assert cut.t == 1.0


def test_a_jump_takes_the_cut_at_once_and_bad_arguments_are_refused():
    _, state = follow_eye(None, (0, 0, 0), R, STEP, DUR, 0.0)
    cut, _ = follow_eye(state, (0, 0, 100), R, STEP, DUR, 0.1)
    assert cut.t == 1.0 and cut.old == cut.new == (0, 0, 100)
    with pytest.raises(ValueError, match="step"):
        follow_eye(None, (0, 0, 0), R, 0.0, DUR, 0.0)
    with pytest.raises(ValueError, match="duration"):
        follow_eye(None, (0, 0, 0), R, STEP, 0.0, 0.0)
