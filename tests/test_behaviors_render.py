"""Rendering: ASCII with statuses, and the SVG renderer's layout and colours."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import py_trees
from behaviors_cases import give_world

from pps_bt.behaviors import STATUS_COLOURS, ascii_tree, give_tree, svg_tree, write_svg

SVG = "{http://www.w3.org/2000/svg}"


def _small():
    root = py_trees.composites.Sequence("Task", memory=True, children=[
        py_trees.behaviours.Success("A"),
        py_trees.composites.Selector("Or", memory=False, children=[
            py_trees.behaviours.Failure("B"), py_trees.behaviours.Running("C")])])
    root.tick_once()
    return root


def test_ascii_shows_every_node_with_its_status():
    text = ascii_tree(_small())
    assert "Task [*]" in text and "A [o]" in text and "B [x]" in text and "C [*]" in text


def test_svg_has_a_box_per_node_coloured_by_status_and_children_below_parents():
    root = _small()
    doc = ET.fromstring(svg_tree(root, title="small"))
    groups = doc.findall(f"{SVG}g")
    assert len(groups) == 5
    by_name = {}
    for g in groups:
        rect = g.find(f"{SVG}rect")
        name = g.find(f"{SVG}title").text.split(" [")[0]
        by_name[name] = (g.get("data-status"), rect.get("fill"), float(rect.get("x")),
                         float(rect.get("y")))
    assert by_name["B"][:2] == ("FAILURE", STATUS_COLOURS["FAILURE"])
    assert by_name["C"][:2] == ("RUNNING", STATUS_COLOURS["RUNNING"])
    assert by_name["A"][:2] == ("SUCCESS", STATUS_COLOURS["SUCCESS"])
    assert by_name["Or"][3] > by_name["Task"][3] and by_name["B"][3] > by_name["Or"][3]
    assert by_name["A"][2] < by_name["B"][2] < by_name["C"][2]       # leaves side by side
    assert by_name["Or"][2] == (by_name["B"][2] + by_name["C"][2]) / 2
    assert len(doc.findall(f"{SVG}line")) == 4


def test_the_give_tree_renders_after_a_run(tmp_path):
    w, skills = give_world()
    tree = give_tree(skills)
    w.runtime.run(tree, time_limit_s=30.0)
    path = write_svg(tree, tmp_path / "give.svg", title="give")
    doc = ET.parse(path).getroot()
    statuses = [g.get("data-status") for g in doc.findall(f"{SVG}g")]
    assert len(statuses) == len(list(tree.iterate()))
    assert "SUCCESS" in statuses and "INVALID" in statuses          # put-back never ran
