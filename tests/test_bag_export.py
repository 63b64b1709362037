"""``pps-bt bag export BAG --topic T --csv``: one row per message, fields flattened."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pytest
from test_bag_playback import recorded_bag

from pps_bt import cli
from pps_bt.bags import BagReader, UnknownTopicError
from pps_bt.bags.export import rows, write_csv


def test_joint_states_export_one_row_per_message_with_flat_fields() -> None:
    bag = BagReader(recorded_bag())
    table = list(csv.DictReader(io.StringIO(write_csv(bag, "/joint_states"))))
    msgs = list(bag.messages("/joint_states"))
    assert len(table) == len(msgs) == bag.counts["/joint_states"]
    k = 10
    names = list(msgs[k].message.name)
    j = names.index("r_elbow")
    assert table[k][f"name.{j}"] == "r_elbow"
    assert float(table[k][f"position.{j}"]) == pytest.approx(float(msgs[k].message.position[j]))
    assert float(table[k]["time_s"]) == pytest.approx(msgs[k].time_s)
    columns, _ = rows(bag, "/left_eye/image_raw")
    assert "data.len" in columns and "data.0" not in columns  # pixels summarised


def test_the_cli_writes_a_file_and_refuses_an_unknown_topic(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]
                                                           ) -> None:
    out = tmp_path / "tree.csv"
    assert cli.main(["bag", "export", str(recorded_bag()), "--topic", "/tree/status",
                     "--csv", "--out", str(out)]) == 0
    table = list(csv.DictReader(out.open()))
    assert len(table) == BagReader(recorded_bag()).counts["/tree/status"]
    assert table[0]["names.0"] == "Give (stoppable)"
    assert cli.main(["bag", "export", str(recorded_bag()), "--topic", "/nope", "--csv"]) == 2
    assert "has no topic /nope" in capsys.readouterr().err
    with pytest.raises(UnknownTopicError):
        write_csv(BagReader(recorded_bag()), "/nope")
