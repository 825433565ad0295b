"""LDM prompts as paper Sec. III-A-1 builds them, for every subtask of both scenarios."""

import pytest

from locoman.perception.prompts import FULL_BODY_DESCRIPTION, generation_prompt, gerund, scenario_prompts
from locoman.tasks import BASKET_RETRIEVAL, TROLLEY_PUSHING


@pytest.mark.parametrize(
    "verb, ing",
    [
        ("pick", "picking"),
        ("place", "placing"),
        ("step", "stepping"),
        ("grab", "grabbing"),
        ("push", "pushing"),
        ("put", "putting"),
        ("lift", "lifting"),
        ("carry", "carrying"),
        ("tie", "tying"),
        ("see", "seeing"),
        ("open", "opening"),
        ("walk", "walking"),
    ],
)
def test_gerund(verb, ing):
    assert gerund(verb) == ing


def test_every_subtask_prompt():
    expected = {
        "box_picked": "A scene of person picking up the box from the floor.",
        "box_placed": "A scene of person placing the box in front of the shelf.",
        "on_box": "A scene of person stepping on the box.",
        "basket_lifted": "A scene of person grabbing the laundry basket from the top of the shelf.",
    }
    prompts = scenario_prompts(BASKET_RETRIEVAL)
    assert list(prompts) == list(BASKET_RETRIEVAL.subtask_names)
    for name, start in expected.items():
        assert prompts[name] == f"{start} {FULL_BODY_DESCRIPTION}"
    s2 = scenario_prompts(TROLLEY_PUSHING)
    assert s2["box_on_trolley"].startswith("A scene of person placing the box on the trolley. The person has dark hair")
    assert s2["trolley_pushed"].startswith("A scene of person pushing the trolley forward.")
    assert all(p.endswith("such a shirt, jeans, and sneakers.") for p in s2.values())


def test_bad_prompts_raise():
    with pytest.raises(ValueError, match="predicate and an object"):
        generation_prompt("push")
    with pytest.raises(ValueError, match="single word"):
        gerund("pick-up")
