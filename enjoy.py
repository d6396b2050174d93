"""Run or record a trained agent: ``python enjoy.py --algo dnc --env Picking-v0`` (see sb3_dnc.enjoy)."""

from sb3_dnc.enjoy import main

if __name__ == "__main__":
    main()
