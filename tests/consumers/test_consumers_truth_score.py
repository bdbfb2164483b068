"""`record`'s verdict against the truth (consumers.truth_score), pure: batches in, figures out."""

from __future__ import annotations

import math

import pytest

from smlc_rover.consumers.feed import Batch
from smlc_rover.consumers.truth_score import BEFORE_TRUTH_MAX, POLICY_RETRY_S, PolicyUnknown, TruthScore


def truth(t: float, gap: float, speed: float = 1.0, vehicle: str = "r1") -> dict:
    return {"vehicle": vehicle, "physics_time": t, "gap": gap, "ego_speed": speed}


def sample(t: float, gap: float, speed: float = 1.0, regime: str = "follow", vehicle: str = "r1") -> dict:
    return {
        "vehicle": vehicle,
        "time": t,
        "state": "ACTIVE",
        "regime": regime,
        "gap": gap,
        "ego_speed": speed,
    }


def batch(samples: list[dict] = (), truths: list[dict] = ()) -> Batch:  # type: ignore[assignment]
    return Batch(0, list(samples), [], frozenset(), (), tuple(truths))


def test_follow_samples_meet_the_truth_interpolated_at_their_own_time() -> None:
    score = TruthScore(lambda vehicle: (0.5, 1.0))  # h 0.5 s, d0 1 m
    score.add(batch(truths=[truth(0.00, 2.0, 1.0), truth(0.02, 2.2, 1.2)]))
    score.add(batch([sample(0.01, 2.15, 1.1), sample(0.015, 9.0, regime="cruise")]))
    (verdict,) = score.verdicts()
    true_gap, true_speed = 2.1, 1.1  # halfway
    believed, true = 2.15 - 1.0 - 0.5 * 1.1, true_gap - 1.0 - 0.5 * true_speed
    assert verdict.samples == 1  # the cruise sample is not a spacing error
    assert verdict.believed_rms == pytest.approx(abs(believed))
    assert verdict.true_rms == pytest.approx(abs(true))
    assert verdict.belief_vs_truth_rms == pytest.approx(0.05)
    assert verdict.min_true_gap == pytest.approx(true_gap) and verdict.unpaired == 0


def test_samples_the_truth_does_not_cover_are_counted_unpaired() -> None:
    score = TruthScore(lambda vehicle: (0.0, 0.0))
    score.add(batch([sample(0.0, 1.0)]))  # before any truth of r1
    score.add(batch(truths=[truth(0.01, 1.0), truth(0.02, 1.0)]))
    score.add(batch([sample(0.005, 1.0), sample(0.015, 1.0), sample(0.05, 1.0)]))
    (verdict,) = score.verdicts()
    assert verdict.samples == 1  # 0.015 only: 0.005 is before the truth, 0.05 after it
    assert verdict.unpaired == 3


def test_samples_arriving_before_the_truth_that_covers_them_are_paired() -> None:
    """Samples and truth come from two publishers: the first samples may arrive first."""
    score = TruthScore(lambda vehicle: (0.0, 0.0))
    score.add(batch([sample(0.01, 1.0), sample(0.02, 2.0)]))  # before any truth of r1
    score.add(batch(truths=[truth(0.01, 1.0), truth(0.02, 2.0)]))
    (verdict,) = score.verdicts()
    assert verdict.samples == 2 and verdict.unpaired == 0
    assert verdict.belief_vs_truth_rms == 0.0


def test_samples_held_for_the_truth_are_bounded() -> None:
    score = TruthScore(lambda vehicle: (0.0, 0.0))
    score.add(batch([sample(0.01 * k, 1.0) for k in range(BEFORE_TRUTH_MAX + 5)]))
    score.add(batch(truths=[truth(0.0, 1.0), truth(0.01 * (BEFORE_TRUTH_MAX + 5), 1.0)]))
    (verdict,) = score.verdicts()
    assert verdict.samples == BEFORE_TRUTH_MAX and verdict.unpaired == 5  # the oldest dropped


def test_a_restarted_simulator_never_pairs_the_old_runs_samples() -> None:
    score = TruthScore(lambda vehicle: (0.0, 0.0))
    score.add(batch(truths=[truth(1.0, 5.0)]))
    score.add(batch([sample(1.5, 5.0)]))  # waits for truth at 1.5 s
    score.add(batch(truths=[truth(0.0, 3.0), truth(2.0, 3.0)]))  # a new run
    (verdict,) = score.verdicts()
    assert verdict.samples == 0 and verdict.unpaired == 1 and math.isnan(verdict.min_true_gap)


def test_a_failed_status_query_is_asked_again_later_and_reported_meanwhile() -> None:
    now, answers = [0.0], [PolicyUnknown("its spacing policy is unknown: no reply"), (0.0, 0.0)]

    def policy_of(vehicle: str) -> tuple[float, float]:
        answer = answers.pop(0)
        if isinstance(answer, Exception):
            raise answer
        return answer

    score = TruthScore(policy_of, clock=lambda: now[0])
    score.add(batch([sample(0.01, 1.0)], [truth(0.0, 1.0), truth(0.1, 1.0)]))
    assert score.verdicts() == [] and "no reply" in score.problems["r1"]
    now[0] = POLICY_RETRY_S / 2
    score.add(batch([sample(0.02, 1.0)]))  # too soon: not asked
    assert len(answers) == 1
    now[0] = POLICY_RETRY_S
    score.add(batch([sample(0.03, 1.0)]))
    (verdict,) = score.verdicts()
    assert verdict.samples == 1 and verdict.unpaired == 2 and score.problems == {}


def test_vehicles_are_judged_apart_and_one_without_samples_is_named() -> None:
    score = TruthScore(lambda vehicle: (0.0, 0.0))
    score.add(batch(truths=[truth(0.0, 1.0, vehicle=v) for v in ("a", "b", "c")]))
    score.add(batch(truths=[truth(0.1, 1.0, vehicle=v) for v in ("a", "b", "c")]))
    score.add(batch([sample(0.05, 1.5, vehicle="a"), sample(0.05, 0.5, vehicle="b")]))
    assert [(v.vehicle, v.samples, v.believed_rms) for v in score.verdicts()] == [
        ("a", 1, 1.5),
        ("b", 1, 0.5),
    ]
    assert list(score.problems) == ["c"] and "no ACTIVE follow sample" in score.problems["c"]
