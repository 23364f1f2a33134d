import os
import sys
from pathlib import Path

os.environ.setdefault("FACEDETAIL_QUIET", "1")
sys.path.insert(0, str(Path(__file__).parent))
