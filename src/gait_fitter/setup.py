from setuptools import find_packages, setup

package_name = 'gait_fitter'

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
    description='12-DOF superquadric walking model tuned at key frames, published as JointState (Sappa et al. 2005, 3.1, 3.3).',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': [
        'fitter = gait_fitter.node:main',
    ]},
)
