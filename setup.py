from glob import glob

from setuptools import find_packages, setup

package_name = 'bearing_twin'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={'bearing_twin': ['model/presets/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config',
         glob('config/*.yaml') + glob('config/*.rviz') + glob('config/*.json')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools', 'numpy', 'numba', 'PyYAML', 'rosbags', 'matplotlib',
                      'scipy', 'tqdm'],
    # `colcon test` (colcon-core's pytest step) runs pytest only for a package that declares it as
    # a test dependency; otherwise it runs `python -m unittest`, which finds none of these tests.
    # extras_require, not tests_require: setuptools >= 72 drops tests_require as an unknown
    # option, so colcon would never see it.
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='bearing_twin developers',
    maintainer_email='dev@bearing-twin.invalid',
    description='Live digital twin of skidding in rolling element bearings.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'twin_node = bearing_twin.ros.twin_node:main',
            'gearbox_twin = bearing_twin.ros.gearbox:main',
            'bearing-twin = bearing_twin.cli:main',
        ],
    },
)
