"""python -m plant_sim"""
import sys

from .cli import main

sys.exit(main())
