"""
The status vocabulary of a road sample, shared by the simulator, the node and replay.

One sample gets exactly one status. The first five come from
:meth:`tirecav_core.simulation.Simulator.step`; the last two are given by the node to a
message that never reached the simulator or that the simulator could not step. The
values are the strings that diagnostics, CSV files and bags carry, so a status compares
equal to its text (``Status.OK == 'ok'``).
"""

from __future__ import annotations

from enum import Enum
from typing import Tuple


class Status(str, Enum):
    """Status of one road sample (``str`` valued: ``Status.OK == 'ok'``)."""

    #: Integrated normally.
    OK = 'ok'
    #: A stamp, height, hub displacement or wheel angle is not a finite number: dropped.
    REJECTED_NONFINITE = 'rejected_nonfinite'
    #: The stamp is not later than the last accepted one: dropped.
    REJECTED_STAMP = 'rejected_stamp'
    #: The interval exceeds ``max_gap_s``: the state restarts at static equilibrium.
    RESET_GAP = 'reset_gap'
    #: The tire would leave the road: integrated with the patch just touching, flagged.
    LOSS_OF_CONTACT = 'loss_of_contact'
    #: The message bytes are not a PointStamped (node only): dropped.
    REJECTED_MALFORMED = 'rejected_malformed'
    #: The simulator raised on the sample (node only): dropped, the stream goes on.
    REJECTED_MODEL = 'rejected_model'

    def __str__(self) -> str:
        """Return the status text."""
        return self.value

    @property
    def rejected(self) -> bool:
        """Return whether a sample with this status is not integrated (no wrench)."""
        return self in REJECTED


#: Statuses of :meth:`Simulator.step`, in the order of :attr:`BatchResult.status` codes.
STEP_STATUSES: Tuple[Status, ...] = (Status.OK, Status.REJECTED_NONFINITE,
                                     Status.REJECTED_STAMP, Status.RESET_GAP,
                                     Status.LOSS_OF_CONTACT)
#: Every status a road sample can be counted under.
ALL_STATUSES: Tuple[Status, ...] = tuple(Status)
#: Statuses whose sample is not integrated and yields no wrench.
REJECTED: Tuple[Status, ...] = (Status.REJECTED_NONFINITE, Status.REJECTED_STAMP,
                                Status.REJECTED_MALFORMED, Status.REJECTED_MODEL)
