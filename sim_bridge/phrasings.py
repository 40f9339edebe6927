"""How an episode's instruction is phrased (sim config `phrasings`): plain data, no MuJoCo.

Below both the config (which checks `phrasings` names one of these) and the task (which draws
an episode's sentence from them), so neither imports the other for it.

"canonical" is the one sentence the earlier checkpoints know; the policy is trained on "train"
(verbs, cube/block, word order) and its language is tested on "heldout", which training never
sees. `{c}` is the target cube's colour.
"""

PHRASINGS: dict[str, tuple[str, ...]] = {
    "canonical": ("put the {c} cube in the bin",),
    "train": (
        "put the {c} cube in the bin",
        "place the {c} block into the bin",
        "pick up the {c} cube and drop it in the bin",
        "move the {c} block to the bin",
        "the {c} cube, into the bin",
        "grab the {c} block and put it in the bin",
    ),
    "heldout": (
        "could you toss the {c} cube into the bin",
        "bin the {c} block",
    ),
}
PHRASINGS["all"] = PHRASINGS["train"] + PHRASINGS["heldout"]
