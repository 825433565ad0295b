"""Text prompts for the image generator, built as paper Sec. III-A-1 describes.

A subtask prompt such as "pick up the box from the floor" starts with its predicate verb ("pick"). The LDM
prompt is

    "A scene of person {predicate}+ing {subtask prompt without predicate}. The person has dark hair and is
    wearing casual clothes such a shirt, jeans, and sneakers."

The fixed full-body description is the paper's, verbatim (including its "such a shirt"); it makes the model
draw the whole person, which the keyframe extraction needs.
"""

from __future__ import annotations

from locoman.tasks.spec import Scenario

FULL_BODY_DESCRIPTION = "The person has dark hair and is wearing casual clothes such a shirt, jeans, and sneakers."
_VOWELS = set("aeiou")


def gerund(verb: str) -> str:
    """The -ing form of an English verb: "pick" -> "picking", "place" -> "placing", "step" -> "stepping",
    "tie" -> "tying"."""
    v = verb.strip().lower()
    if not v.isalpha():
        raise ValueError(f"the predicate must be a single word, got {verb!r}")
    if v.endswith("ie"):
        return v[:-2] + "ying"
    if v.endswith("e") and not v.endswith(("ee", "ye", "oe")) and len(v) > 2:
        return v[:-1] + "ing"
    # Short consonant-vowel-consonant verbs double their final consonant (step, grab, put, drop).
    if (
        len(v) >= 3
        and v[-1] not in _VOWELS | set("wxy")
        and v[-2] in _VOWELS
        and v[-3] not in _VOWELS
        and sum(ch in _VOWELS for ch in v) == 1
    ):
        return v + v[-1] + "ing"
    return v + "ing"


def generation_prompt(subtask_prompt: str) -> str:
    """The LDM prompt for one subtask prompt (its first word is the predicate)."""
    words = subtask_prompt.strip().rstrip(".").split()
    if len(words) < 2:
        raise ValueError(f"a subtask prompt needs a predicate and an object, got {subtask_prompt!r}")
    predicate, rest = words[0], " ".join(words[1:])
    return f"A scene of person {gerund(predicate)} {rest}. {FULL_BODY_DESCRIPTION}"


def scenario_prompts(scenario: Scenario) -> dict[str, str]:
    """Subtask name -> LDM prompt, in subtask order."""
    return {s.name: generation_prompt(s.prompt) for s in scenario.subtasks}
