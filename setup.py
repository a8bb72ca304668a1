from glob import glob

from setuptools import find_packages, setup

package_name = 'airmotor_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/datasheets', glob('config/datasheets/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
        ('share/' + package_name + '/urdf', glob('urdf/*.xacro')),
        ('share/' + package_name + '/layouts', glob('layouts/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='airmotor_sim maintainers',
    maintainer_email='maintainer@example.com',
    description=('ROS 2 simulation of an N-vane pneumatic air motor '
                 '(after Luo, Wang et al., WCE 2008).'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'airmotor_sim = airmotor_sim.cli:main',
            'motor_node = airmotor_sim.ros.motor_node:main',
            'motor_lifecycle_node = airmotor_sim.ros.motor_lifecycle_node:main',
            'speed_controller = airmotor_sim.ros.speed_controller:main',
            'record = airmotor_sim.ros.recorder_node:main',
            'live_view = airmotor_sim.ros.live_view:main',
        ],
    },
)
