import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'gait_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'launch'), glob('launch/*.py')),
        (os.path.join('share', package_name, 'config'), glob('config/*.yaml')),
        (os.path.join('share', package_name, 'urdf'), glob('urdf/*')),
    ],
    package_data={package_name: ['py.typed']},
        install_requires=['setuptools'],
    zip_safe=False,
    maintainer='gait developers',
    maintainer_email='gait@example.org',
    description='Orchestration of the gait pipeline: offline process, bag play/record/import, demo, config, URDF, launch.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': [
        'process = gait_bringup.process:main',
        'play = gait_bringup.play:main',
        'record = gait_bringup.record:main',
        'import = gait_bringup.import_footage:main',
        'demo = gait_bringup.demo:main',
        'demo_hosts = gait_bringup.demo_hosts:main',
    ]},
)
