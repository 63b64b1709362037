"""The column index under churn: growth past its first capacity, slot reuse, late columns."""

from __future__ import annotations

import random

from pps_bt.knowledge import OPC, Agent, Object, Relation, evaluate, parse

QUERIES = [
    "kind == object and valence < -0.5",
    "valence >= 0 or has emotions",
    "not (label == duck) and kind == object",
    "position[2] > 0.2 && present == true",
    "score != 3",
    "score < 'm'",
    "has tags[1]",
    "body_parts.head.confidence > 0.5",
    "relation(self, holds, ?) or relation(?, holds, self)",
    "relation(?, holds, ?)",
    "stamp.time_s <= 5 and stamp.source == perception",
    "emotions.happy > 0.2 || area == shared",
]


def _reference(opc: OPC, queries: list[str]) -> dict[str, list[int]]:
    entities = opc.all()
    views = [e.query_view() for e in entities]
    triples = [(e.subject, e.verb, e.object) for e in entities if isinstance(e, Relation)]
    out = {}
    for query in queries:
        node = parse(query)
        out[query] = [
            e.id for e, v in zip(entities, views, strict=True) if evaluate(node, v, triples)
        ]
    return out


def test_index_agrees_with_the_reference_under_random_churn() -> None:
    rng = random.Random(7)
    clock = [0.0]
    opc = OPC(clock=lambda: clock[0])
    names: list[str] = []
    counter = 0
    for step in range(700):
        clock[0] = step * 0.01
        action = rng.random()
        if action < 0.45 or len(names) < 5:
            counter += 1
            name = f"e{counter}"
            props = {}
            if rng.random() < 0.5:
                props["score"] = rng.choice([1, 3, 3.0, "a", "z", True, -2.5])
            if rng.random() < 0.3:
                props["tags"] = [rng.choice("abc") for _ in range(rng.randint(0, 3))]
            if rng.random() < 0.3:
                props["emotions"] = {"happy": rng.uniform(-1, 1)}
            if rng.random() < 0.7:
                opc.add(
                    Object(
                        name=name,
                        valence=rng.uniform(-1, 1),
                        label=rng.choice([None, "duck", "cup"]),
                        position=rng.choice([None, (0.0, 0.0, rng.uniform(-1, 1))]),
                        present=rng.random() < 0.5,
                        area=rng.choice([None, "shared", "human"]),
                        properties=props,
                    ),
                    source=rng.choice(["perception", "tree"]),
                )
            else:
                opc.add(
                    Agent(
                        name=name,
                        properties=props,
                        body_parts={"head": ((0.0, 0.0, 1.0), rng.uniform(0, 1))},
                    ),
                    source="perception",
                )
            names.append(name)
        elif action < 0.75:
            name = rng.choice(names)
            change = rng.choice(
                [
                    {"valence": rng.uniform(-1, 1)}
                    if opc.get(name).kind == "object"
                    else {"present": False},
                    {"score": rng.choice([None, 3, "b"])},
                    {"tags": rng.choice([None, ["x", "y"]])},
                    {"emotions": {"happy": rng.uniform(-1, 1)}},
                    {},
                ]
            )
            opc.set(name, source=rng.choice(["perception", "tree"]), **change)
        elif action < 0.85 and len(names) >= 2:
            subject, obj = rng.sample(names, 2)
            if f"{subject} holds {obj}" not in opc:
                opc.add(Relation(subject=subject, verb="holds", object=obj), source="perception")
        else:
            name = names.pop(rng.randrange(len(names)))
            opc.delete(name)
        if step % 70 == 0 or step > 695:
            expected = _reference(opc, QUERIES)
            for query in QUERIES:
                assert [e.id for e in opc.ask(query)] == expected[query], (step, query)
    assert len(opc) > 64  # the index grew past its first capacity
    late = "tags[0] == a or score == 1"  # a column first asked for at the end
    assert [e.id for e in opc.ask(late)] == _reference(opc, [late])[late]
