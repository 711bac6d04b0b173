"""The person's side of a live session, from the phone app's topics into the result database beside the
plans (:mod:`hrieval.store.app`, schema v3): app sessions and the repetitions of each exercise.

What the app sends (``docs/topics.md``) and what is stored:

- ``/hu_app_user_tracking`` ``true`` opens a session (unless one is open); ``false`` ends it;
- ``/huro_app_circle`` ``{data: true}`` is one repetition of the current exercise: its count in the session
  (1, 2, ... per exercise) and the Unix time it arrived; a repetition with no open session opens one first.
  Every repetition the app reports is stored, also in mode 1, where the loop has no exercise to finish;
- ``/hrieval/app_session`` (``std_msgs/String``, optional) says who and what: JSON ``{"participant": "P07",
  "exercise": "touch"}`` (either key). A participant id is anonymous (letters, digits, ``-``, ``_``, ``.``;
  a name or an e-mail address is refused); a new participant ends the open session. Without it the
  participant is an id made up per bridge (``anon-`` and 8 hex digits) and the exercise ``touch`` (the
  paper's touch-the-circle task; the app's ids are ``touch``, ``hold``, ``swipe``).

A session is also ended when the live run ends. Its ``info`` names the live run (``run_id``) and the
session's ``campaign_id`` is the run's campaign, so ``read_app_sessions`` and the dashboard put the person's
task next to the robot's plans. Without a database (``db_path=None``) the sessions are counted only.
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hrieval.store.app import (
    EXERCISE_RE,
    PARTICIPANT_RE,
    add_repetition,
    end_app_session,
    start_app_session,
)

#: The exercise of a repetition when the app did not say (the app's "Touch the circle").
DEFAULT_EXERCISE = "touch"


@dataclass(frozen=True)
class AppSetting:
    """What ``/hrieval/app_session`` set (None: unchanged)."""

    participant: str | None = None
    exercise: str | None = None


def parse_app_setting(data: object) -> AppSetting:
    """The setting of a ``/hrieval/app_session`` message's ``data``: JSON ``{"participant": id, "exercise":
    name}``, both keys optional.

    Raises:
        ValueError: not a string, bad JSON, unknown keys, a participant id that is not anonymous (1-64
            letters, digits, ``-``, ``_`` or ``.``) or an exercise name that is not 1-64 letters, digits,
            spaces, ``-``, ``_`` or ``.``.
    """
    from hrieval.live.messages import string_data, string_json_object

    spec = string_json_object(string_data(data), ("participant", "exercise"), '{"participant": id, "exercise": name}')
    who, what = spec.get("participant"), spec.get("exercise")
    if who is not None and not (isinstance(who, str) and PARTICIPANT_RE.match(who)):
        raise ValueError(f"participant {who!r} is not an anonymous id of 1-64 letters, digits, '-', '_' or '.'")
    if what is not None and not (isinstance(what, str) and EXERCISE_RE.match(what)):
        raise ValueError(f"exercise {what!r} is not 1-64 letters, digits, spaces, '-', '_' or '.'")
    return AppSetting(who, what)


class AppSessionRecorder:
    """App sessions and repetitions of one live run, stored as they arrive (a call per message; the caller
    serialises the calls). Store errors are raised (:class:`~hrieval.errors.StoreError`); the state is then
    as before the call.

    Args:
        db_path: the result database (None: count only).
        campaign_id: the live run's campaign, stored with each session.
        info: JSON-able, stored with each session (the live run's id, experiment, ...).
        participant: the anonymous id until ``/hrieval/app_session`` says otherwise (None: ``anon-`` + 8 hex).
    """

    def __init__(
        self,
        db_path: str | Path | None,
        *,
        campaign_id: int | None = None,
        info: dict[str, Any] | None = None,
        participant: str | None = None,
    ) -> None:
        self.db_path = db_path
        self.campaign_id = campaign_id
        self.info = dict(info or {})
        self.participant = participant or f"anon-{secrets.token_hex(4)}"
        self.exercise = DEFAULT_EXERCISE
        self.session_key: str | None = None
        """The open session (None: none)."""
        self.counts: dict[str, int] = {}
        """exercise -> repetitions in the open session."""
        self.sessions: list[str] = []
        """Keys of the sessions started, oldest first."""

    def setting(self, s: AppSetting, at: float) -> None:
        """Apply a ``/hrieval/app_session`` setting (a new participant ends the open session)."""
        if s.participant is not None and s.participant != self.participant:
            self.end(at)
            self.participant = s.participant
        if s.exercise is not None:
            self.exercise = s.exercise

    def tracking(self, on: bool, at: float) -> None:
        """``/hu_app_user_tracking``: true opens a session (unless one is open), false ends it."""
        if on:
            self._open(at)
        else:
            self.end(at)

    def repetition(self, at: float) -> int:
        """``/huro_app_circle``: one repetition of the current exercise; returns its count in the session."""
        key = self._open(at)
        count = self.counts.get(self.exercise, 0) + 1
        if self.db_path is not None:
            add_repetition(self.db_path, session_key=key, exercise=self.exercise, count=count, at=at)
        self.counts[self.exercise] = count
        return count

    def end(self, at: float) -> None:
        """End the open session (if any)."""
        key = self.session_key
        if key is None:
            return
        if self.db_path is not None:
            end_app_session(self.db_path, session_key=key, ended_at=at)
        self.session_key, self.counts = None, {}

    def _open(self, at: float) -> str:
        if self.session_key is not None:
            return self.session_key
        key = f"app-{int(at * 1000)}-{secrets.token_hex(3)}"
        if self.db_path is not None:
            start_app_session(
                self.db_path,
                session_key=key,
                participant=self.participant,
                started_at=at,
                campaign_id=self.campaign_id,
                info=self.info,
            )
        self.session_key, self.counts = key, {}
        self.sessions.append(key)
        return key
