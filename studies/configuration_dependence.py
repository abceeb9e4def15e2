"""Run the 'configuration-dependence' study: `python studies/configuration_dependence.py [--quick] [--out DIR] [--params FILE]`.

The study itself lives in `flexcontrol.study_defs.configuration_dependence`; results go to DIR/configuration-dependence/.
"""

import sys

from flexcontrol.studies import main

if __name__ == "__main__":
    sys.exit(main("configuration-dependence"))
