"""Run the 'robustness' study: `python studies/robustness.py [--quick] [--out DIR] [--params FILE] [--executor local|dask|serial]`.

The study itself lives in `flexcontrol.study_defs.robustness`; results go to DIR/robustness/.
"""

import sys

from flexcontrol.studies import main

if __name__ == "__main__":
    sys.exit(main("robustness"))
