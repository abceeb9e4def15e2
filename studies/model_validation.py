"""Run the 'model-validation' study: `python studies/model_validation.py [--quick] [--out DIR] [--params FILE]`.

The study itself lives in `flexcontrol.study_defs.model_validation`; results go to DIR/model-validation/.
"""

import sys

from flexcontrol.studies import main

if __name__ == "__main__":
    sys.exit(main("model-validation"))
