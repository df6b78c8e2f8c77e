"""Write requirements.lock from a `pip install --dry-run --report` JSON report."""

import json
import sys

# rclpy's DDS implementation comes through this extra of the metapackage.
EXTRAS = {'ros-jazzy-rclpy': '[fastrtps]'}
# colcon-core caps setuptools below 80: the venv's own setuptools is kept.
SKIP = {'setuptools'}


def main(report_path: str, lock_path: str) -> None:
    """Pin every resolved distribution of the report into the lock file."""
    with open(report_path) as f:
        report = json.load(f)
    pins = sorted(((i['metadata']['name'], i['metadata']['version'])
                   for i in report['install']), key=lambda t: t[0].lower())
    with open(lock_path, 'w') as f:
        f.write('# Pinned environment for make demo / make test (Python 3.11, x86_64).\n'
                '# Regenerate with `make lock` from requirements.in.\n')
        for name, version in pins:
            if name.lower() not in SKIP:
                f.write(f'{name}{EXTRAS.get(name, "")}=={version}\n')


if __name__ == '__main__':
    main(sys.argv[1], sys.argv[2])
