import pathlib
import sys

# The examples are scripts, not a package: import them from examples/python.
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
