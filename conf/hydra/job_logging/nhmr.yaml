# The job's log (Hydra's job_logging, selected in conf/config.yaml): plain lines on stderr, and the
# same lines with time and level in the job folder's app.log (the file Hydra names after the job).
version: 1
formatters:
  plain:
    format: '%(message)s'
  timed:
    format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
handlers:
  console:
    class: logging.StreamHandler
    formatter: plain
    stream: ext://sys.stderr
  file:
    class: logging.FileHandler
    formatter: timed
    filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
root:
  level: INFO
  handlers: [console, file]
disable_existing_loggers: false
