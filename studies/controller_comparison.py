"""Run the 'controller-comparison' study: `python studies/controller_comparison.py [--quick] [--out DIR] [--params FILE]`.

The study itself lives in `flexcontrol.study_defs.controller_comparison`; results go to DIR/controller-comparison/.
"""

import sys

from flexcontrol.studies import main

if __name__ == "__main__":
    sys.exit(main("controller-comparison"))
