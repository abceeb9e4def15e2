"""Run the 'open-loop-response' study: `python studies/open_loop_response.py [--quick] [--out DIR] [--params FILE]`.

The study itself lives in `flexcontrol.study_defs.open_loop_response`; results go to DIR/open-loop-response/.
"""

import sys

from flexcontrol.studies import main

if __name__ == "__main__":
    sys.exit(main("open-loop-response"))
