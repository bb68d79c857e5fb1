"""Pure unit tests (no SUMO, no scenario files) of :mod:`env.task.curriculum`: Algorithm 1's phases,
Algorithm 2's thresholds and bonuses, evaluation mode and the registry. The curricula through
a real env are in ``tests/test_env.py`` and ``tests/test_env_checkers.py``."""

from __future__ import annotations

import numpy as np
import pytest

from env.task.curriculum import (
    CURRICULA,
    C2Config,
    N,
    NoCurriculum,
    PhasedDropout,
    PredictedDropout,
    make_curriculum,
)


def test_c1_phase_drops_the_last_p_future_states():
    """Algorithm 1: in phase p, future states N-p+1..N are dropped, the rest kept."""
    c = PhasedDropout()
    action = np.zeros((3, 2))
    for p in range(N + 1):
        c.set_phase(p)
        drop, bonus = c.drop(action)
        expected = [i >= N - p + 1 for i in range(1, N + 1)]
        assert drop.shape == (3, N)
        assert (drop == expected).all(), (p, drop)
        assert drop[0].sum() == p
        np.testing.assert_array_equal(bonus, 0.0)
        assert (c.drop(None)[0] == expected).all()
    for bad in (-1, N + 1):
        with pytest.raises(ValueError, match="phase"):
            c.set_phase(bad)
    assert PhasedDropout(phase=3).phase == 3
    assert PhasedDropout.phases == N + 1


def test_c1_lead_drops_the_next_future_state_in_that_share_of_steps_only():
    """The ramp before a phase change (``c1_ramp``): in phase p with lead q, future states N-p+1..N
    stay dropped, N-p is dropped in about q of the (env, step) draws, the rest are kept; the draws
    repeat with the seed."""
    c = PhasedDropout()
    c.set_phase(1, lead=0.3, seed=7)
    masks = np.concatenate([c.drop(np.zeros((50, 2)))[0] for _ in range(40)])
    assert masks[:, N - 1].all() and not masks[:, : N - 2].any()
    assert abs(masks[:, N - 2].mean() - 0.3) < 0.03
    c.set_phase(1, lead=0.3, seed=7)
    again = np.concatenate([c.drop(np.zeros((50, 2)))[0] for _ in range(40)])
    np.testing.assert_array_equal(masks, again)
    c.set_phase(1)  # lead 0: Algorithm 1 exactly
    assert (c.drop(np.zeros((4, 2)))[0] == (np.arange(1, N + 1) >= N)).all()
    for bad in ({"lead": 1.0}, {"lead": -0.1}):
        with pytest.raises(ValueError, match="lead"):
            c.set_phase(1, **bad)
    with pytest.raises(ValueError, match="last phase"):
        c.set_phase(N, lead=0.5)


def test_c1_ramp_schedule_rises_before_each_change_and_is_zero_elsewhere():
    from train.config import c1_lead, c1_phase

    shares = (0.2,) * 5
    leads = {i: c1_lead(i, 100, shares, 4, c1_phase(i, 100, shares)) for i in range(100)}
    assert [leads[i] for i in range(15, 21)] == [0.0, 0.2, 0.4, 0.6, 0.8, 0.0]  # phase 1 starts at 20
    assert [i for i, q in leads.items() if q] == [*range(16, 20), *range(36, 40), *range(56, 60), *range(76, 80)]
    assert all(c1_lead(i, 100, shares, 0, c1_phase(i, 100, shares)) == 0.0 for i in range(100))


def test_c2_drops_where_pred_reaches_kappa_and_adds_psi():
    """Algorithm 2: future state i is dropped iff pred >= kappa_i; each drop adds psi_i."""
    cfg = C2Config()
    c = PredictedDropout(config=cfg)
    preds = np.array([-1.0, -0.75, -0.7, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0, 5.0, -5.0])
    action = np.column_stack([np.zeros_like(preds), np.zeros_like(preds), preds])
    drop, bonus = c.drop(action)
    for k, pred in enumerate(preds):
        p = min(max(pred, -1.0), 1.0)
        expected = [p >= kap for kap in cfg.kappa]
        assert list(drop[k]) == expected, pred
        assert bonus[k] == pytest.approx(sum(psi for psi, d in zip(cfg.psi, expected, strict=True) if d))
    # kappa decreasing: the dropped states are always a suffix (i = j..N)
    for row in drop:
        assert list(row) == sorted(row)
    assert bonus[list(preds).index(1.0)] == pytest.approx(1.0)
    assert bonus[list(preds).index(-1.0)] == 0.0
    # at reset there is no pred: nothing is dropped in training
    d0, b0 = c.drop(None)
    assert not d0.any() and d0.shape == (1, N) and b0.tolist() == [0.0]
    assert c.action_dim == 3 and PhasedDropout.action_dim == 2


def test_c2_custom_config():
    c = PredictedDropout(config=C2Config(kappa=(0.9, 0.1, 0.0, -0.9), psi=(4.0, 3.0, 2.0, 1.0)))
    drop, bonus = c.drop(np.array([[0.0, 0.0, 0.05]]))
    assert drop.tolist() == [[False, False, True, True]]
    assert bonus.tolist() == [3.0]


def test_c2_psi_min_speed_pays_psi_only_to_a_moving_ego():
    """``psi_min_speed``: the bonus is paid on steps where the ego moves at least that fast; the
    dropout itself still follows pred."""
    action = np.array([[0.0, 0.0, 1.0]] * 4)
    speed = np.array([-5.0, 0.99, 1.0, 12.0])  # reversing earns nothing either
    gated = PredictedDropout(config=C2Config(psi_min_speed=1.0))
    drop, bonus = gated.drop(action, speed=speed)
    assert drop.all()
    assert bonus.tolist() == pytest.approx([0.0, 0.0, 1.0, 1.0])
    assert PredictedDropout().drop(action, speed=speed)[1].tolist() == pytest.approx([1.0] * 4)  # default: always
    assert PredictedDropout(config=C2Config(psi_min_speed=1.0), evaluation=True).drop(action)[1].tolist() == [0.0] * 4
    with pytest.raises(ValueError, match="needs the ego's speed"):
        gated.drop(action)


@pytest.mark.parametrize("bad", [-1.0, 0.0, float("nan"), float("inf"), True, "1"])
def test_c2_config_rejects_a_bad_psi_min_speed(bad):
    with pytest.raises(ValueError, match="psi_min_speed"):
        C2Config(psi_min_speed=bad)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kappa": (0.75, 0.25, 0.25, -0.75)}, "kappa must be strictly decreasing"),
        ({"kappa": (-0.75, -0.25, 0.25, 0.75)}, "kappa must be strictly decreasing"),
        ({"psi": (0.1, 0.2, 0.3, 0.4)}, "psi must be strictly decreasing"),
        ({"psi": (0.4, 0.3, 0.3, 0.1)}, "psi must be strictly decreasing"),
        ({"kappa": (0.5, 0.0, -0.5)}, "kappa needs 4 values"),
        ({"psi": (0.4, 0.3, 0.2, 0.1, 0.0)}, "psi needs 4 values"),
    ],
)
def test_c2_config_rejects_bad_thresholds(kwargs, match):
    with pytest.raises(ValueError, match=match):
        C2Config(**kwargs)


@pytest.mark.parametrize("name", sorted(CURRICULA))
def test_evaluation_mode_drops_everything(name):
    c = make_curriculum(name, evaluation=True)
    action = np.array([[0.1, 0.2, -1.0], [0.0, 0.0, 1.0]])[:, : c.action_dim]
    drop, bonus = c.drop(action)
    assert drop.shape == (2, N) and drop.all()
    np.testing.assert_array_equal(bonus, 0.0)
    assert c.drop(None)[0].all()
    if name == "c1":
        c.set_phase(0)  # even phase 0 (nothing dropped in training) sees nothing at evaluation
        assert c.drop(action)[0].all()


def test_none_always_drops_everything():
    c = NoCurriculum()
    for action in (None, np.zeros((4, 2))):
        drop, bonus = c.drop(action)
        assert drop.all()
        np.testing.assert_array_equal(bonus, 0.0)
    assert c.drop(np.zeros((4, 2)))[0].shape == (4, N)


def test_make_curriculum():
    assert isinstance(make_curriculum("c1", phase=2), PhasedDropout)
    assert make_curriculum("c1", phase=2).phase == 2
    assert make_curriculum("c2").evaluation is False
    with pytest.raises(ValueError, match="unknown curriculum 'c3'"):
        make_curriculum("c3")
