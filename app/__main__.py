import sys

from app.window import main

sys.exit(main())
