"""``micropos run centring --replay BAG``: the estimator and the centring node re-run on a recorded run.

The bag's ``/pickup/raw``, both ``/table/<axis>/controller_state`` and ``/clock`` are republished (micropos_bag's
player, in order, paced by the centring's ``/plant/progress`` as the plant paces it) into a ``pickup_estimator``
and a ``centring`` node started with the parameters the recording job gave them (the bag's
``micropos_node_settings``), changed by the user's ``-p NODE.PARAM:=VALUE``. The centring is started as the
recording job started it, and what it decides for each recorded revolution (its ``/centring/status``) is set
beside what the recorded centring decided.

The replay is open loop: the set-points the replayed centring publishes go to no controller, and the recorded
table moves as it moved. With the recorded settings every cycle agrees with the recording: the estimator is
deterministic on the same samples, and a lock-step centring is too (its set-points hold from a step they name,
``AxisReference.apply_at_step``), so the recorded moves are the ones the replayed centring commands. With other
settings cycle 1 (before any move) is the comparison that means most; later cycles measure what the recorded
moves did, and the replayed centring may not take the recorded table as settled on its own set-points.

Refused with :class:`ReplayError` (exit 2): a path that is not a bag, a bag without ``/pickup/raw`` and
``/centring/status`` (another tool's, or a run without a centring), a bag whose ``/pickup/raw`` is not of the
batch type the estimator takes (recorded before the samples travelled in batches), a parameter override of an
unknown node.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from micropos_bringup.jobs.graph_job import GraphJob, JobError
from micropos_common.batches import BATCH_TYPES
from micropos_common.topics import PICKUP_RAW

REPLAY_NODES = ("pickup_estimator", "centring")
RAW_TYPE = BATCH_TYPES[PICKUP_RAW]   # what the estimator subscribes to
RECORDED_TOPICS = ("/clock", "/pickup/raw", "/table/x/controller_state", "/table/y/controller_state")
STATE_MEASURING, STATE_CENTRED, STATE_FAILED, STATE_PAUSED = 1, 3, 4, 5     # micropos_msgs/CentringStatus


class ReplayError(ValueError):
    """A bag or a request a replay cannot run on."""


def cycle_decisions(statuses) -> list[dict]:
    """The centring's decision on each measured revolution, in order: every status past measuring (moving,
    centred, failed, coarse) with a finite eccentricity, a repeat of the same status counted once. Revolution i
    is decision i (the message's ``cycle`` field has moved on to the next cycle by the time it says ``moving``).
    ``statuses``: CentringStatus messages (rclpy's or decoded from a bag)."""
    out: list[dict] = []
    seen: set = set()
    for st in statuses:
        if st.state <= STATE_MEASURING or st.state == STATE_PAUSED or not math.isfinite(st.eccentricity):
            continue
        key = (int(st.cycle), int(st.state), str(st.message))
        if key in seen:
            continue
        seen.add(key)
        out.append({"revolution": len(out) + 1, "eccentricity_m": float(st.eccentricity),
                    "eccentricity_x_m": float(st.eccentricity_x), "eccentricity_y_m": float(st.eccentricity_y),
                    "fit_residual_rms_m": float(st.fit_residual_rms), "state": int(st.state),
                    "message": str(st.message)})
    return out


def replay_settings(node_settings: dict | None, bag_dir: Path, overrides: dict[str, dict]) -> tuple[dict, list]:
    """The replayed nodes' parameters: the recorded ones (a ``model_file`` that no longer exists is looked for
    beside the bag, where a run folder keeps it), then ``overrides``; and notes on what was assumed."""
    notes = []
    unknown = sorted(set(overrides) - set(REPLAY_NODES))
    if unknown:
        raise ReplayError(f"-p names node(s) {', '.join(unknown)}; a replay runs {', '.join(REPLAY_NODES)}")
    if node_settings is None:
        notes.append("the bag does not say how its nodes were started (recorded before micropos_node_settings): "
                     "the nodes' defaults are used")
    out = {}
    for name in REPLAY_NODES:
        params = dict((node_settings or {}).get(name, {}))
        model = params.get("model_file")
        if model and not Path(model).exists():
            beside = bag_dir.parent / Path(model).name
            if beside.exists():
                params["model_file"] = str(beside)
            else:
                notes.append(f"{name}: the recorded model file {model} is gone: the default model is used")
                params.pop("model_file")
        params.update(overrides.get(name, {}))
        params["use_sim_time"] = True
        out[name] = params
    return out, notes


def run_centring_replay(bag: Path, run_dir: Path, overrides: dict[str, dict] | None = None, progress=None) -> dict:
    from std_srvs.srv import Trigger

    from micropos_bag.playback import playback_plan, split_at_step
    from micropos_bag.player_node import BagPlayer
    from micropos_bag.reader import BagError, BagReader, MessageDecoder
    from micropos_common import qos, topics
    from micropos_msgs.msg import CentringStatus

    say = progress or (lambda text: None)
    try:
        with BagReader(bag) as reader:
            raw_type = next((i.type for i in reader.topics if i.name == PICKUP_RAW), RAW_TYPE)
            if raw_type != RAW_TYPE:
                raise ReplayError(f"{bag}: its /pickup/raw carries {raw_type}, not {RAW_TYPE}: recorded before the "
                                  "samples travelled in batches, it cannot feed this estimator (the bag tools still "
                                  "read it)")
            plan = playback_plan(reader, [t for t in RECORDED_TOPICS if t in {i.name for i in reader.topics}],
                                 require=("/pickup/raw", topics.CENTRING_STATUS))
            status_info = reader.topic(topics.CENTRING_STATUS)
            decoder = MessageDecoder([status_info])
            status_msgs = list(reader.messages([topics.CENTRING_STATUS]))
            decoded = [decoder.decode(m) for m in status_msgs]
            recorded = cycle_decisions(decoded)
            bag_dir = reader.bag_dir
    except BagError as exc:
        raise ReplayError(str(exc)) from exc
    settings, notes = replay_settings(plan.node_settings, Path(bag_dir), overrides or {})
    # the replayed centring reports every estimate it takes: the start below waits for exactly the recorded one
    settings["centring"].setdefault("progress_period_steps", 1)
    # The recorded centring said its first status ("started") when it had taken in the inputs of its first
    # recorded_start_steps steps: the replay starts it once it has taken in exactly those. Its first revolution is
    # timed from the first controller state after the start, so a start one state off (10 steps) measures another
    # revolution, which may run into the recorded move. Bags from before the status said so: the start goes where
    # the recorder logged that status, which may be some steps late.
    recorded_start_steps = (int(decoded[0].steps_taken) if decoded and hasattr(decoded[0], "steps_taken")
                            else None)
    if recorded_start_steps is not None:
        plan, n_before = split_at_step(plan, recorded_start_steps - 1)
    else:
        notes.append("the bag's centring statuses carry no steps_taken (recorded before they did): the replay "
                     "starts the centring where the recorder logged its first status, which may shift the first "
                     "revolution")
        start_log_ns = status_msgs[0].log_time_ns if status_msgs else plan.messages[-1].log_time_ns + 1
        n_before = sum(1 for m in plan.messages if m.log_time_ns < start_log_ns)
    last_raw_before = max((k for m, k in zip(plan.messages[:n_before], plan.steps[:n_before], strict=True)
                           if m.topic == "/pickup/raw" and k is not None), default=None)
    for note in notes:
        say(note)
    statuses: list = []
    with GraphJob(REPLAY_NODES, settings, run_dir, None, say) as job:
        node = job.node
        node.create_subscription(CentringStatus, topics.CENTRING_STATUS, statuses.append, qos.STATUS_QOS)
        # the controller states reach the centring where the recording put them among the estimates
        player = BagPlayer(node, plan, rate=0.0, expect=("centring",),
                           sync_topics=tuple(t for t in RECORDED_TOPICS if t.endswith("controller_state")))
        # every replayed topic has a reader in the two nodes (the estimator's raw, the centring's states, both
        # nodes' /clock): none of the first messages may go out before it has matched
        job.wait_subscribed(list(player.publishers.values()))
        executor = job.session.executor

        def spin_once(timeout: float) -> None:
            executor.spin_once(timeout_sec=timeout)

        if not player.wait_for_consumers(spin_once, 20.0):
            raise JobError("the centring's /plant/progress did not reach the replay in 20 s")
        client = node.create_client(Trigger, topics.CENTRE_SERVICE)
        if not job.spin_until(client.service_is_ready, 20.0):
            raise JobError("the centring node's start service did not appear")
        say(f"replaying {len(plan.messages)} recorded messages ({plan.duration_ns * 1e-9:.1f} s) into the estimator "
            "and the centring")
        t0 = time.monotonic()

        def finished() -> bool:
            return any(s.state in (STATE_CENTRED, STATE_FAILED) for s in statuses)

        # up to the recorded start: acknowledged by every reader (a reader that had not matched the player on its
        # own side yet acknowledges only once it has) and taken in by the centring, then the start
        player.play(spin_once, finished, before_index=n_before)
        if not player.wait_for_acks(10.0):
            raise JobError("the replayed messages before the recorded start were not acknowledged in 10 s")
        if last_raw_before is not None and not player.wait_taken("centring", last_raw_before, spin_once, 20.0):
            raise JobError(f"the centring did not take in the estimate of step {last_raw_before} in 20 s")
        future = client.call_async(Trigger.Request())
        if not job.spin_until(future.done, 10.0) or not future.result().success:
            raise JobError(f"the centring node did not start: {future.result().message if future.done() else ''}")
        player.play(spin_once, finished)
        # what the last samples lead to: the centring's answer to the end of the stream
        job.spin_until(finished, 5.0)
        wall_s = time.monotonic() - t0
    replayed = cycle_decisions(statuses)
    cycles = []
    for i in range(max(len(recorded), len(replayed))):
        row = {"revolution": i + 1}
        if i < len(replayed):
            row.update(replayed[i])
        else:
            row["message"] = ("not measured by the replay: its centring takes the recorded table as settled only "
                              "on its own set-points, and the recorded moves went elsewhere")
        if i < len(recorded):
            row["recorded_eccentricity_m"] = recorded[i]["eccentricity_m"]
            row["recorded_message"] = recorded[i]["message"]
        if i < len(recorded) and i < len(replayed):
            row["difference_m"] = replayed[i]["eccentricity_m"] - recorded[i]["eccentricity_m"]
        cycles.append(row)
    first = cycles[0] if cycles else {}
    return {"bag": str(bag), "recorded_start_steps_taken": recorded_start_steps,
            "start_steps_taken": int(statuses[0].steps_taken) if statuses else None,
            "first_cycle_eccentricity_m": first.get("eccentricity_m", math.nan),
            "recorded_first_cycle_eccentricity_m": first.get("recorded_eccentricity_m", math.nan),
            "first_cycle_difference_m": first.get("difference_m", math.nan), "cycles": cycles,
            "node_settings": settings, "notes": notes, "messages_replayed": player.published, "wall_time_s": wall_s,
            "pacing_stalls": player.stalls,
            "statuses": [{"sim_time_s": st.header.stamp.sec + 1e-9 * st.header.stamp.nanosec,
                          "steps_taken": int(st.steps_taken), "cycle": int(st.cycle), "state": int(st.state),
                          "message": str(st.message)}
                         for st in statuses]}
