from setuptools import find_packages, setup

package_name = 'gait_keyframes'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    package_data={package_name: ['data/*.json', 'py.typed']},
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='gait developers',
    maintainer_email='gait@example.org',
    description='Key frames (trajectory valleys), mid-stance peaks, footprints and cadence (Sappa et al. 2005, 3.3).',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': [
        'keyframes = gait_keyframes.node:main',
    ]},
)
