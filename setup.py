"""worm_ros (the ROS 2 nodes) and worm_sim (the physics library, no ROS imports).

Installs as a plain Python project into the venv (``make env``) or as an ament_python package
with colcon (see README, "Ordinary ROS 2 packages").
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'worm_ros'
NODES = {
    'worm_sim_node': 'worm_ros.sim_node',
    'worm_valve_controller': 'worm_ros.valve_controller',
    'worm_gait_manager': 'worm_ros.gait_manager',
    'worm_recorder': 'worm_ros.recorder',
    'worm_shadow': 'worm_ros.shadow_node',
    'worm_bringup': 'worm_ros.bringup',
}
TOOLS = {
    'worm_bag_repair': 'worm_ros.bag_repair',
    'worm_report': 'worm_ros.report',
}

setup(
    name=PACKAGE,
    version='0.1.0',
    description='ROS 2 valve controller, digital twin and gait manager of an earthworm-like soft robot',
    license='Apache-2.0',
    python_requires='>=3.12',
    packages=find_packages(include=['worm_ros', 'worm_ros.*', 'worm_sim', 'worm_sim.*']),
    package_data={'worm_sim': ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', ['config/worm.yaml', 'config/robot.yaml', 'config/fastdds.xml']),
        (f'share/{PACKAGE}/config/scenes', sorted(glob('config/scenes/*.yaml'))),
    ],
    install_requires=['numpy', 'scipy', 'pyserial', 'rosbags', 'pyyaml'],
    entry_points={
        'console_scripts': [f'{name} = {module}:main' for name, module in
                            {**NODES, **TOOLS}.items()],
    },
)
