"""Policy functions (--policy) that raise what is not an Exception, for tests/test_security.py."""

import numpy as np


class Mine(KeyboardInterrupt):
    """Not a Ctrl-C: the policy's own subclass of KeyboardInterrupt."""


def straight(obs):
    return np.zeros(1)


def base(obs):
    raise BaseException("x")


def exits(obs):
    raise SystemExit(3)


def generator_exit(obs):
    raise GeneratorExit("g")


def its_own_interrupt(obs):
    raise Mine("m")


def ctrl_c(obs):
    raise KeyboardInterrupt
