"""Zoo-style training at the repository root: ``python train.py --algo dnc --env Picking-v0`` (see sb3_dnc.train)."""

from sb3_dnc.train import main

if __name__ == "__main__":
    main()
