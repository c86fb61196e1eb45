"""The textbook's worked examples, trajdyn's numbers beside the book's.

Run as ``python -m trajdyn.examples`` (or ``trajdyn examples``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trajdyn.dynamics import accel, gravload, rne
from trajdyn.kinematics import fkine
from trajdyn.models import planar3r, puma560


@dataclass(frozen=True)
class Example:
    """One worked example: what was computed, the book's value and ours."""

    title: str
    quantity: str
    book: np.ndarray
    ours: np.ndarray
    tolerance: float

    @property
    def error(self) -> float:
        return float(np.max(np.abs(self.ours - self.book)))

    @property
    def ok(self) -> bool:
        return self.error <= self.tolerance


def examples() -> list[Example]:
    """Example 1 (Puma 560 forward dynamics) and example 2 (planar 3R, modified DH)."""
    q1 = np.deg2rad([-60.0, 90.0, 30.0, 0.0, 0.0, 0.0])
    q2 = np.deg2rad([10.0, 20.0, 30.0])
    r3 = planar3r()
    return [
        Example(
            "Example 1: Puma 560, accel(q=[-60,90,30,0,0,0] deg, qd=0, tau=1 N m)",
            "qdd (rad/s^2)",
            np.array([0.6697, 2.1099, 8.8318, 5.1985, 5.8652, 5.1509]),
            accel(puma560(), q1, np.zeros(6), np.ones(6)),
            1e-4,
        ),
        Example(
            "Example 2: planar 3R, rne(q=[10,20,30] deg, qd=[1,2,3], qdd=[0.5,1,1.5])",
            "tau (N m)",
            np.array([851.7198, 636.6980, 296.7687]),
            rne(r3, q2, [1.0, 2.0, 3.0], [0.5, 1.0, 1.5]),
            1e-4,
        ),
        Example(
            "Example 2: planar 3R, fkine of frame 3",
            "T (m)",
            np.array(
                [[0.5, -0.8660, 0, 6.537], [0.8660, 0.5, 0, 2.195], [0, 0, 1, 0], [0, 0, 0, 1]]
            ),
            fkine(r3, q2, frames=True)[2],
            1e-3,
        ),
    ]


def report() -> str:
    """The examples as text: book, ours, max error, and whether it is within tolerance."""
    lines = []
    np.set_printoptions(precision=4, suppress=True)
    for ex in examples():
        lines.append(ex.title)
        lines.append(f"  {ex.quantity}")
        lines.append(f"    book: {np.array2string(ex.book, prefix='          ')}")
        lines.append(f"    ours: {np.array2string(ex.ours, prefix='          ')}")
        status = "ok" if ex.ok else "MISMATCH"
        lines.append(
            f"    max |ours - book| = {ex.error:.2e} (tolerance {ex.tolerance:g}): {status}"
        )
    q2 = np.deg2rad([10.0, 20.0, 30.0])
    lines.append("Example 2, the exercise's check: gravload(planar3r, q) =")
    lines.append(f"    {gravload(planar3r(), q2)} N m")
    return "\n".join(lines)


def main() -> int:
    print(report())
    return 0 if all(ex.ok for ex in examples()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
