from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'cellmap_planner'
share = os.path.join('share', package_name)


def tree_data_files(top):
    """
    Return ``data_files`` entries installing every file under ``top``.

    Each directory below ``top`` becomes one entry ``share/<package>/<dir>``,
    so files added later (a new demo world, another map) are installed
    without editing this file.  Hidden files and ``__pycache__`` are skipped.
    """
    entries = []
    for dirpath, dirnames, filenames in os.walk(top):
        dirnames[:] = sorted(d for d in dirnames
                             if not d.startswith('.') and d != '__pycache__')
        files = sorted(os.path.join(dirpath, f) for f in filenames
                       if not f.startswith('.') and not f.endswith('.pyc'))
        if files:
            entries.append((os.path.join(share, dirpath), files))
    return entries


setup(
    name=package_name,
    version='0.1.0',
    # Only the product: the library, the node, the CLI and the demo.  The test and benchmark
    # drivers (test/, bench/, tools/) stay in the checkout.
    packages=find_packages(include=[package_name, package_name + '.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        (share, ['package.xml']),
        (os.path.join(share, 'launch'), sorted(glob('launch/*.launch.py'))),
    ] + tree_data_files('config'),
    install_requires=['setuptools'],
    # Run time needs only rclpy, common_interfaces (ROS packages, from rosdep or the
    # ros-jazzy-* wheels) and numpy; these features need more:
    #   fast:  the compiled (numba) kernels, about 6x faster builds than numpy;
    #   maps:  map_server YAML files and their PGM/PNG images (map_yaml, cost_file, the demo);
    #   plots: the pictures of the CLI and the demo client.
    # pip install '.[fast,maps,plots]'
    extras_require={
        'fast': ['numba'],
        'maps': ['pillow', 'pyyaml'],
        'plots': ['matplotlib'],
    },
    zip_safe=True,
    maintainer='cellmap_planner maintainers',
    maintainer_email='cellmap_planner@example.com',
    description='Exact multi-objective (Pareto) grid route planning with the cell mapping '
                'method, as a library, a CLI and a ROS 2 node.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'planner_node = cellmap_planner.ros.node:main',
            'demo_client = cellmap_planner.ros.demo_client:main',
            'cellmap = cellmap_planner.cli:main',
        ],
    },
)
