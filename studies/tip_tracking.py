"""Run the 'tip-tracking' study: `python studies/tip_tracking.py [--quick] [--out DIR] [--params FILE]`.

The study itself lives in `flexcontrol.study_defs.tip_tracking`; results go to DIR/tip-tracking/.
"""

import sys

from flexcontrol.studies import main

if __name__ == "__main__":
    sys.exit(main("tip-tracking"))
