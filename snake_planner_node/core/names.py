"""The names a user picks from: searches, rankers, search backends. Defined here once, with no imports, so
that the CLI's argument parsers take their choices from the core at no start-up cost; settings.py and
rankers.py check values against the same tuples."""

SEARCHES = ("exhaustive", "greedy", "tiered", "beam", "gait")
TREE_SEARCHES = ("exhaustive", "greedy", "tiered", "beam")   # the searches that build a tree (gait does not)
RANKER_NAMES = ("all", "random", "oracle", "svm")
BACKENDS = ("inline", "local", "ray")   # inline: in the calling process (library use, fake worlds in tests)
REMOTE_BACKENDS = ("local", "ray")      # what a user picks on the command line (inline is for library use)
