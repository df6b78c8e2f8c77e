"""Install the tirecav_ros ament_python package (tirecav_core and tirecav_ros)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'tirecav_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'config'), glob('config/*.yaml')),
        (os.path.join('share', package_name, 'launch'), glob('launch/*.launch.py')),
    ],
    package_data={'tirecav_core': ['data/*.yaml', 'data/*.csv']},
    install_requires=['setuptools', 'numpy', 'scipy', 'PyYAML', 'tqdm', 'pyfar'],
    # rosbags: the bag writer subclasses its MCAP storage (internals of 0.11).
    # test: what `colcon test` needs to find and run the pytest suite (colcon-core looks
    # for pytest here; tests_require is not used: colcon-core caps setuptools below 80).
    # mcap: the stream reader of bags cut short; pyuff: UFF dataset 58 files; fleet: the
    # Dask cluster of `tirecav fleet`.
    extras_require={'plot': ['matplotlib'], 'uff': ['pyuff'],
                    'fleet': ['dask', 'distributed'],
                    'bags': ['rosbags>=0.11.9,<0.12', 'mcap==1.6.0'],
                    'test': ['pytest', 'mcap==1.6.0', 'mcap-ros2-support==0.6.0']},
    zip_safe=True,
    maintainer='tirecav maintainers',
    maintainer_email='tirecav@example.com',
    description='Coupled tire / air-cavity spindle-load model with cavity controls.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'tirecav = tirecav_ros.cli:main',
            'spindle_loads_node = tirecav_ros.spindle_loads_node:main',
        ],
        # The integration-test kit's fixtures (tirecav_run_node, tirecav_domain_id).
        'pytest11': ['tirecav = tirecav_ros.testing'],
    },
)
