"""The warning that an update was skipped because a loss or gradient was not finite."""


class SkippedUpdate(UserWarning):
    """An NPG step, value fit, BC or DDPG gradient step left out, the model kept as it was. dexrl's CLI shows
    every one (a run may skip at many iterations), not only the first per line of code as Python does."""
