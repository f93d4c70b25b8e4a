# openapi-python-client's settings for the lab's notebook client.
project_name_override: cartpole-lab-client
package_name_override: cartpole_lab_client
post_hooks: []
