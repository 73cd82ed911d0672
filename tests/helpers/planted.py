"""What an attacker could plant in a shared cache."""

import os


class Planted:
    """A pickle that, when read, creates a marker directory: stands for an attacker's code.

    Args:
        marker: the directory that reading the pickle creates.
    """

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))
