"""The old name of tools/dev_env.py, kept so that ``python3.11 tools/setup.py [demo|test] ...`` still works.

Not a setuptools script: it only runs tools/dev_env.py with the same arguments.
"""
import pathlib
import runpy

if __name__ == "__main__":
    runpy.run_path(str(pathlib.Path(__file__).with_name("dev_env.py")), run_name="__main__")
